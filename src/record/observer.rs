//! The observer: decides, by cadence (triggers as data, not scattered
//! `if step % n`), which messages a step produces, and builds them. It reads
//! the state and bins positions; it knows no physics.

use super::wire::{
    encode, CheckpointMsg, DiagnosticsMsg, ParticlesMsg, SlicesMsg, StopMsg, Topic, TracersMsg,
    WindowWire,
};
use crate::config::{Cadences, RunConfig};
use crate::error::{ConfigError, MessageError};
use crate::sim::{AnySim, Simulation};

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
    pub topic: Topic,
    /// Step (sequence, wrapped to u32 on disk).
    pub step: u64,
    /// Simulated time in ns (log_time).
    pub log_time: u64,
    /// Payload (MessagePack; JSON for [`Topic::Foxglove`]).
    pub data: Vec<u8>,
}

/// Builds the messages of a run step by step.
pub struct Observer {
    frames: Periodic,
    tracers: Periodic,
    window: Periodic,
    sample: Periodic,
    checkpoint: Periodic,
    /// `/foxglove/particles`, when the config records it.
    foxglove: Option<Periodic>,
    /// Scratch space of the point clouds' packed points.
    cloud: Vec<u8>,
    grid: Vec<u32>,
    config_hash: String,
    counts: [Vec<u32>; 2],
    samples: u32,
    first_step: u64,
}

use super::wire::log_time;

impl Observer {
    /// An observer for a run with these cadences, starting at a checkpoint
    /// step (accumulators empty, which the cadence rules guarantee).
    pub fn new(c: &Cadences, grid: &[u32], dim: usize, config_hash: &str) -> Self {
        let grid: Vec<u32> = grid.iter().take(dim).copied().collect();
        let boxes: usize = grid.iter().map(|&g| g as usize).product();
        Observer {
            frames: Periodic(c.frame_every),
            tracers: Periodic(c.tracer_frame_every),
            window: Periodic(c.slice_window),
            sample: Periodic(c.sample_every),
            checkpoint: Periodic(c.checkpoint_every),
            foxglove: c.foxglove_every.map(Periodic),
            cloud: Vec::new(),
            grid,
            config_hash: config_hash.to_string(),
            counts: [vec![0; boxes], vec![0; boxes]],
            samples: 0,
            first_step: 0,
        }
    }

    /// The observer of a (validated) configuration.
    pub fn of(cfg: &RunConfig) -> Result<Self, ConfigError> {
        Ok(Observer::new(
            &cfg.cadences()?,
            &cfg.record.grid,
            cfg.dim().n(),
            &cfg.hash_hex(),
        ))
    }

    /// The open `/slices` window (what a `/stop` message keeps).
    pub fn window(&self) -> WindowWire {
        WindowWire {
            first_step: self.first_step,
            samples: self.samples,
            counts1: self.counts[0].clone(),
            counts2: self.counts[1].clone(),
        }
    }

    /// Continues an open window (from a `/stop` message at `step`).
    pub fn restore_window(&mut self, w: &WindowWire, step: u64) -> Result<(), MessageError> {
        let boxes = self.counts[0].len();
        if w.counts1.len() != boxes || w.counts2.len() != boxes {
            return Err(MessageError::new(
                Topic::Stop.name(),
                Some(step),
                format!(
                    "window counts have {} and {} boxes, the base grid {boxes}",
                    w.counts1.len(),
                    w.counts2.len()
                ),
            ));
        }
        self.counts = [w.counts1.clone(), w.counts2.clone()];
        self.samples = w.samples;
        self.first_step = w.first_step;
        Ok(())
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
        let mut cells = [0usize; D];
        let mut stride = [0usize; D];
        let mut st = 1usize;
        for d in 0..D {
            let g = self.grid[d] as usize;
            scale[d] = g as f64 / lengths[d];
            cells[d] = g;
            stride[d] = st;
            st *= g;
        }
        let [c1, c2] = &mut self.counts;
        sim.for_each_alive(|species, x| {
            let mut k = 0usize;
            for d in 0..D {
                k += crate::math::grid_cell(x[d], scale[d], cells[d]) * stride[d];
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
    pub fn observe(
        &mut self,
        sim: &mut AnySim,
        initial: bool,
        force_checkpoint: bool,
    ) -> Vec<Message> {
        crate::on_sim!(sim, s => self.observe_d(s, initial, force_checkpoint))
    }

    fn observe_d<const D: usize>(
        &mut self,
        sim: &mut Simulation<D>,
        initial: bool,
        force_checkpoint: bool,
    ) -> Vec<Message> {
        let step = sim.step_index();
        let dt = sim.setup.dt;
        let lt = log_time(step, dt);
        let mut out = Vec::new();
        let mut push = |topic: Topic, data: Vec<u8>| {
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
            push(Topic::Particles, encode(&ParticlesMsg::of(sim.state(), dt)));
        }
        if self.tracers.fires(step) {
            push(Topic::Tracers, encode(&TracersMsg::of(sim.state(), dt)));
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
            // An empty window has no first step (what a fresh observer
            // holds, so a stop right after a window matches a resume's).
            self.samples = 0;
            self.first_step = 0;
            push(Topic::Slices, encode(&msg));
            push(
                Topic::Diagnostics,
                encode(&DiagnosticsMsg::from(&sim.diagnostics())),
            );
        }
        if self.foxglove.is_some_and(|f| f.fires(step)) {
            push(
                Topic::Foxglove,
                super::foxglove::of_state(sim.state(), dt, &mut self.cloud),
            );
        }
        if self.checkpoint.fires(step) || force_checkpoint {
            push(
                Topic::Checkpoint,
                encode(&CheckpointMsg::of(sim.state(), dt, &self.config_hash)),
            );
        }
        out
    }

    /// A checkpoint of the current step alone (a run whose last step is a
    /// resume point written before, off the cadence).
    pub fn checkpoint_message(&self, sim: &mut AnySim) -> Message {
        crate::on_sim!(sim, s => self.checkpoint_message_d(s))
    }

    fn checkpoint_message_d<const D: usize>(&self, sim: &mut Simulation<D>) -> Message {
        let step = sim.step_index();
        let dt = sim.setup.dt;
        Message {
            topic: Topic::Checkpoint,
            step,
            log_time: log_time(step, dt),
            data: encode(&CheckpointMsg::of(sim.state(), dt, &self.config_hash)),
        }
    }

    /// The `/stop` message of a run stopped after the current step.
    pub fn stop_message(&self, sim: &mut AnySim, reason: &str) -> Message {
        crate::on_sim!(sim, s => self.stop_message_d(s, reason))
    }

    fn stop_message_d<const D: usize>(&self, sim: &mut Simulation<D>, reason: &str) -> Message {
        let step = sim.step_index();
        let dt = sim.setup.dt;
        let msg = StopMsg {
            step,
            time: step as f64 * dt,
            reason: reason.to_string(),
            checkpoint: CheckpointMsg::of(sim.state(), dt, &self.config_hash),
            window: self.window(),
        };
        Message {
            topic: Topic::Stop,
            step,
            log_time: log_time(step, dt),
            data: encode(&msg),
        }
    }
}
