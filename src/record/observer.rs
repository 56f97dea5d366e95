//! The observer: decides, by cadence (triggers as data, not scattered
//! `if step % n`), which messages a step produces, and builds them. It reads
//! the state and bins positions; it knows no physics.

use super::wire::{
    encode, topic, CheckpointMsg, DiagnosticsMsg, ParticlesMsg, SlicesMsg, TracersMsg,
};
use crate::config::RecordConfig;
use crate::sim::Simulation;

/// A periodic trigger: fires at steps that are multiples of `period`.
#[derive(Clone, Copy, Debug)]
pub struct Periodic(pub u64);

impl Periodic {
    /// Whether it fires at `step`.
    pub fn fires(&self, step: u64) -> bool {
        step.is_multiple_of(self.0)
    }
}

/// One encoded message.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// Topic.
    pub topic: &'static str,
    /// Step (sequence, wrapped to u32 on disk).
    pub step: u64,
    /// Simulated time in ns (log_time).
    pub log_time: u64,
    /// MessagePack payload.
    pub data: Vec<u8>,
}

/// Builds the messages of a run step by step.
pub struct Observer {
    frames: Periodic,
    tracers: Periodic,
    window: Periodic,
    sample: Periodic,
    checkpoint: Periodic,
    grid: Vec<u32>,
    config_hash: String,
    counts: [Vec<u32>; 2],
    samples: u32,
    first_step: u64,
}

/// Simulated time of a step in integer nanoseconds.
pub fn log_time(step: u64, dt: f64) -> u64 {
    (step as f64 * dt * 1e9).round() as u64
}

impl Observer {
    /// An observer for a run with these cadences, starting at a checkpoint
    /// step (accumulators empty, which the cadence rules guarantee).
    pub fn new(rc: &RecordConfig, dim: usize, config_hash: &str) -> Self {
        let grid: Vec<u32> = rc.grid.iter().take(dim).copied().collect();
        let boxes: usize = grid.iter().map(|&g| g as usize).product();
        Observer {
            frames: Periodic(rc.frame_every),
            tracers: Periodic(rc.tracer_every),
            window: Periodic(rc.slice_window),
            sample: Periodic(rc.sample_every),
            checkpoint: Periodic(rc.checkpoint_every),
            grid,
            config_hash: config_hash.to_string(),
            counts: [vec![0; boxes], vec![0; boxes]],
            samples: 0,
            first_step: 0,
        }
    }

    /// Whether `step` is a checkpoint step.
    pub fn is_checkpoint(&self, step: u64) -> bool {
        self.checkpoint.fires(step)
    }

    fn sample_counts<const D: usize>(&mut self, sim: &Simulation<D>) {
        let lengths = sim.setup.lengths;
        // Per-axis constants hoisted out of the particle loop (it runs every
        // `sample_every` steps over every particle: the recorder's main cost).
        let mut scale = [0.0; D];
        let mut last = [0usize; D];
        let mut stride = [0usize; D];
        let mut st = 1usize;
        for d in 0..D {
            let g = self.grid[d] as usize;
            scale[d] = g as f64 / lengths[d];
            last[d] = g - 1;
            stride[d] = st;
            st *= g;
        }
        let [c1, c2] = &mut self.counts;
        sim.for_each_alive(|species, x| {
            let mut k = 0usize;
            for d in 0..D {
                k += ((x[d] * scale[d]) as usize).min(last[d]) * stride[d];
            }
            if species == 1 {
                c1[k] += 1;
            } else {
                c2[k] += 1;
            }
        });
        if self.samples == 0 {
            self.first_step = sim.step_index();
        }
        self.samples += 1;
    }

    /// The messages of the current step (after it was taken, or at the
    /// start for step 0 / a resume point). `force_checkpoint` adds a
    /// checkpoint off-cadence (the last step of a run). `initial` marks the
    /// first observation of a segment: samples are not taken there (they
    /// belong to the window that ended at it).
    pub fn observe<const D: usize>(
        &mut self,
        sim: &mut Simulation<D>,
        initial: bool,
        force_checkpoint: bool,
    ) -> Vec<Message> {
        let step = sim.step_index();
        let dt = sim.setup.dt;
        let lt = log_time(step, dt);
        let mut out = Vec::new();
        let mut push = |topic: &'static str, data: Vec<u8>| {
            out.push(Message {
                topic,
                step,
                log_time: lt,
                data,
            })
        };
        if !initial && self.sample.fires(step) {
            self.sample_counts(sim);
        }
        if self.frames.fires(step) {
            push(topic::PARTICLES, encode(&ParticlesMsg::of(sim.state(), dt)));
        }
        if self.tracers.fires(step) {
            push(topic::TRACERS, encode(&TracersMsg::of(sim.state(), dt)));
        }
        if !initial && self.window.fires(step) {
            let boxes = self.counts[0].len();
            let msg = SlicesMsg {
                step,
                time: step as f64 * dt,
                dim: D as u32,
                grid: self.grid.clone(),
                lengths: sim.setup.lengths.to_vec(),
                first_step: self.first_step,
                sample_every: self.sample.0,
                samples: self.samples,
                counts1: std::mem::replace(&mut self.counts[0], vec![0; boxes]),
                counts2: std::mem::replace(&mut self.counts[1], vec![0; boxes]),
            };
            self.samples = 0;
            push(topic::SLICES, encode(&msg));
            push(
                topic::DIAGNOSTICS,
                encode(&DiagnosticsMsg::from(&sim.diagnostics())),
            );
        }
        if self.checkpoint.fires(step) || force_checkpoint {
            push(
                topic::CHECKPOINT,
                encode(&CheckpointMsg::of(sim.state(), dt, &self.config_hash)),
            );
        }
        out
    }
}
