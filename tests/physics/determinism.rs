//! Bit-for-bit determinism: repeat runs, thread counts, seeds, in-memory
//! checkpoint/resume, serialisation, and one golden hash.

use crate::common;

use chanmix::config::RunConfig;
use chanmix::sim::{Setup, Simulation, State};
use common::*;
use std::sync::OnceLock;

/// The hash after `steps` steps of a fresh run, on a pool of `threads` threads.
fn hash_on<const D: usize>(c: &RunConfig, steps: u64, threads: usize) -> String {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| {
            let mut sim = Simulation::<D>::new(c).unwrap();
            sim.run(steps).unwrap();
            sim.state_hash()
        })
}

fn small_3d(extra: &[&str]) -> RunConfig {
    let mut ov = vec![
        "domain.lx=0.001",
        "domain.ly=0.0004",
        "domain.lz=0.0002",
        "particles.initial=\"filled\"",
    ];
    ov.extend_from_slice(extra);
    cfg("paper-3d", &ov)
}

#[test]
fn same_seed_same_hash_and_different_seeds_differ() {
    // (initial hash, hash after 500 steps)
    let run = |c: &RunConfig| {
        let mut sim = Simulation::<2>::new(c).unwrap();
        let h0 = sim.state_hash();
        sim.run(500).unwrap();
        (h0, sim.state_hash())
    };
    let c = cfg("quick-2d", &[]);
    let a = run(&c);
    assert_eq!(a, run(&c));
    // A different seed, and one differing only in a high bit: already
    // the initial states differ.
    for seed in ["2", "4294967297"] {
        let b = run(&cfg("quick-2d", &[&format!("seed={seed}")]));
        assert_ne!(a.0, b.0, "seed {seed}");
        assert_ne!(a.1, b.1, "seed {seed}");
    }
}

/// The initial state of the small 3D box (fill and tracer burn-in take
/// ~2 s, so it is built once and shared by the tests).
fn initial_3d() -> &'static State<3> {
    static S: OnceLock<State<3>> = OnceLock::new();
    S.get_or_init(|| Simulation::<3>::new(&small_3d(&[])).unwrap().into_state())
}

/// The hash after `steps` steps from `st`, on a pool of `threads` threads.
fn hash_from<const D: usize>(c: &RunConfig, st: &State<D>, steps: u64, threads: usize) -> String {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| {
            let mut sim = Simulation::from_state(Setup::<D>::new(c), st.clone());
            sim.run(steps).unwrap();
            sim.state_hash()
        })
}

#[test]
fn thread_count_never_changes_a_result() {
    // quick-2d from scratch (fill, tracer burn-in and steps on each pool;
    // ~640 particles are one rayon chunk of 2048 in the particle passes,
    // but the tracer pool and the list build split).
    let q = cfg("quick-2d", &[]);
    let h: Vec<String> = [1, 2, 4]
        .iter()
        .map(|&t| hash_on::<2>(&q, 2000, t))
        .collect();
    println!("quick-2d: {h:?}");
    assert!(h.iter().all(|x| *x == h[0]), "quick-2d: {h:?}");
    // A 2D box with ~2,500 particles and a small 3D box with ~3,800 (two
    // chunks each), stepped on each pool from one initial state.
    let long = cfg("quick-2d", &["domain.lx=0.008"]);
    let d3 = small_3d(&[]);
    assert!(long.expected_particles() > 2048.0 && d3.expected_particles() > 2048.0);
    let st = Simulation::<2>::new(&long).unwrap().into_state();
    let h: Vec<String> = [1, 2, 4]
        .iter()
        .map(|&t| hash_from(&long, &st, 1500, t))
        .collect();
    println!("long-2d: {h:?}");
    assert!(h.iter().all(|x| *x == h[0]), "long-2d: {h:?}");
    let h: Vec<String> = [1, 2, 4]
        .iter()
        .map(|&t| hash_from(&d3, initial_3d(), 800, t))
        .collect();
    println!("small-3d: {h:?}");
    assert!(h.iter().all(|x| *x == h[0]), "3D: {h:?}");
}

/// A run of 2n steps equals n steps, a checkpoint, and n more from it.
fn check_resume<const D: usize>(c: &RunConfig, start: Option<&State<D>>, n: u64) {
    let fresh = || match start {
        None => Simulation::<D>::new(c).unwrap(),
        Some(st) => Simulation::from_state(Setup::<D>::new(c), st.clone()),
    };
    let mut whole = fresh();
    whole.run(2 * n).unwrap();
    let want = whole.state_hash();

    let mut first = fresh();
    first.run(n).unwrap();
    let st: State<D> = first.state().clone();
    let mid = first.state_hash();
    // The first half may go on after the checkpoint was taken.
    first.run(n).unwrap();
    assert_eq!(
        first.state_hash(),
        want,
        "taking a checkpoint changed the run"
    );

    // Resume from the in-memory copy.
    let mut resumed = Simulation::from_state(Setup::<D>::new(c), st.clone());
    assert_eq!(resumed.state_hash(), mid);
    resumed.run(n).unwrap();
    assert_eq!(resumed.state_hash(), want, "in-memory resume differs");

    // Resume through MessagePack (named fields).
    let bytes = rmp_serde::to_vec_named(&st).unwrap();
    let back: State<D> = rmp_serde::from_slice(&bytes).unwrap();
    assert_eq!(back, st);
    assert_eq!(back.hash_hex(), mid, "serialisation changed the hash");
    let mut resumed = Simulation::from_state(Setup::<D>::new(c), back);
    resumed.run(n).unwrap();
    assert_eq!(
        resumed.state_hash(),
        want,
        "resume after rmp round trip differs"
    );
}

#[test]
fn checkpoint_resume_is_bit_identical() {
    let c = cfg("quick-2d", &[]);
    // 2n = 10,000 steps spans the tracer step at 9,170.
    assert!(c.sde_every() > 5000 && c.sde_every() < 10_000);
    check_resume::<2>(&c, None, 5000);
    // Odd n, and a stirred closed box where lists are rebuilt often.
    let closed = cfg(
        "quick-2d",
        &[
            "physics.inflow=false",
            "turbulence.enabled=false",
            "physics.drag=\"stokes\"",
        ],
    );
    check_resume::<2>(&closed, None, 777);
    check_resume::<3>(&small_3d(&[]), Some(initial_3d()), 300);
}

#[test]
fn state_hash_survives_serialisation() {
    let c = cfg("quick-2d", &[]);
    let mut sim = Simulation::<2>::new(&c).unwrap();
    sim.run(1234).unwrap();
    let st = sim.state().clone();
    for bytes in [
        rmp_serde::to_vec_named(&st).unwrap(),
        rmp_serde::to_vec(&st).unwrap(),
    ] {
        let back: State<2> = rmp_serde::from_slice(&bytes).unwrap();
        assert_eq!(back.hash_hex(), st.hash_hex());
    }
    // The hash sees every field: one bit of one velocity changes it.
    let mut other = st.clone();
    other.particles.vel[3][1] = f64::from_bits(other.particles.vel[3][1].to_bits() ^ 1);
    assert_ne!(other.hash_hex(), st.hash_hex());
    let mut other = st.clone();
    other.tracers.chi[0] = f64::from_bits(other.tracers.chi[0].to_bits() ^ 1);
    assert_ne!(other.hash_hex(), st.hash_hex());
}

/// quick-2d, seed 1, after 2000 steps. This pins the exact bits of the
/// physics on every machine: an INTENDED change of the physics, the random
/// streams, the step order or the state layout must update this literal
/// (and say so in the change); anything else that changes it is a bug.
const GOLDEN_QUICK_2D_SEED1_2000: &str = "228e513ae094cb764aca2d825e7ddbec";

#[test]
fn golden_hash_quick_2d() {
    let c = cfg("quick-2d", &["seed=1"]);
    let h = hash_on::<2>(&c, 2000, 2);
    println!("quick-2d seed 1, 2000 steps: {h}");
    assert_eq!(h, GOLDEN_QUICK_2D_SEED1_2000);
}
