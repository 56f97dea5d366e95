//! Helpers shared by the integration tests.
#![allow(dead_code)]

use chanmix::config::RunConfig;
use chanmix::math::Vector;
use chanmix::sim::turbulence::TracerPool;
use chanmix::sim::{Counters, Particles, Setup, Simulation, State};

/// A preset with `key=value` overrides, validated (not forced).
pub fn cfg(preset: &str, overrides: &[&str]) -> RunConfig {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let c = RunConfig::preset(preset, &o).expect("config parses");
    c.validate(false).expect("config validates");
    c
}

/// The (empty) tracer pool of a run with the turbulence off.
pub fn empty_pool<const D: usize>() -> TracerPool<D> {
    TracerPool {
        chi: Vec::new(),
        acc: Vec::new(),
        vel: Vec::new(),
        steps: 0,
    }
}

/// A hand-built state at step `step` holding the given particles
/// (ids 0, 1, ...; species from y; tracer 0; zero accelerations).
pub fn hand_state<const D: usize>(
    step: u64,
    ly: f64,
    pos: &[Vector<D>],
    vel: &[Vector<D>],
) -> State<D> {
    let mut p = Particles::<D>::default();
    for (k, (x, v)) in pos.iter().zip(vel).enumerate() {
        p.push(
            k as u64,
            if x[1] < 0.5 * ly { 1 } else { 2 },
            0,
            *x,
            *v,
            step,
        );
    }
    State {
        step,
        next_id: pos.len() as u64,
        particles: p,
        tracers: empty_pool(),
        inflow_debt: 0.0,
        counters: Counters::default(),
    }
}

/// A simulation of a hand-built state, with its initial forces computed.
pub fn hand_sim<const D: usize>(cfg: &RunConfig, st: State<D>) -> Simulation<D> {
    let mut sim = Simulation::from_state(Setup::<D>::new(cfg), st);
    sim.initialize_forces();
    sim
}

/// The deterministic generator of test inputs (splitmix64).
#[allow(unused_imports)]
pub use chanmix::rng::SplitMix64 as Rng;

/// Neumaier-compensated sum: error <= 2u|S| + O(n u^2) sum|x|, i.e.
/// negligible next to the bounds the tests check.
pub fn exact_sum(xs: impl IntoIterator<Item = f64>) -> f64 {
    let (mut s, mut c) = (0.0f64, 0.0f64);
    for x in xs {
        let t = s + x;
        if s.abs() >= x.abs() {
            c += (s - t) + x;
        } else {
            c += (x - t) + s;
        }
        s = t;
    }
    s + c
}

/// Area (2D) or volume (3D) fraction of the particles in the state.
pub fn fraction<const D: usize>(cfg: &RunConfig, n: usize) -> f64 {
    n as f64 * chanmix::math::particle_measure(D, cfg.material.radius) / cfg.box_measure()
}
