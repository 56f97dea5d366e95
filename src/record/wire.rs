//! On-disk ("transport") types, kept apart from the simulation's own
//! structs: versioned, flat arrays (n x D row-major), MessagePack with named
//! fields. Conversions from and to the state live here, at the boundary.

use crate::config::RunConfig;
use crate::error::MessageError;
use crate::math::Vector;
use crate::sim::turbulence::TracerPool;
use crate::sim::{AnySim, Counters, Diagnostics, Particles, Setup, Simulation, State};
use serde::{Deserialize, Serialize};

/// Version of the recording format (messages, metadata, channels).
pub const FORMAT_VERSION: u32 = 2;

/// The channels of a recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// `/particles`: particle frames.
    Particles,
    /// `/tracers`: tracer-pool frames.
    Tracers,
    /// `/slices`: base-grid slice counts.
    Slices,
    /// `/diagnostics`: per-window diagnostics.
    Diagnostics,
    /// `/foxglove/particles`: the particles as a `foxglove.PointCloud` in
    /// JSON, for Foxglove ([`super::foxglove`]). Only in a recording whose
    /// config sets `record.foxglove = true`: its channel is added with its
    /// first message, so recordings without it are what they always were.
    Foxglove,
    /// `/checkpoint`: full-state checkpoints.
    Checkpoint,
    /// `/stop`: where a run stopped early on request, with what a resume
    /// needs to continue there. Only in a stopped `.partial`: its channel
    /// is added when the stop is written, and a resume drops it, so complete
    /// recordings never hold it.
    Stop,
}

impl Topic {
    /// The channels every recording has, created with the file, in the
    /// order they are written within one step.
    pub const RECORDED: [Topic; 5] = [
        Topic::Particles,
        Topic::Tracers,
        Topic::Slices,
        Topic::Diagnostics,
        Topic::Checkpoint,
    ];

    /// Every topic chanmix writes, in the order they are written within
    /// one step (the order the reader checks).
    pub const ALL: [Topic; 7] = [
        Topic::Particles,
        Topic::Tracers,
        Topic::Slices,
        Topic::Diagnostics,
        Topic::Foxglove,
        Topic::Checkpoint,
        Topic::Stop,
    ];

    /// The topic name on disk.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Particles => "/particles",
            Topic::Tracers => "/tracers",
            Topic::Slices => "/slices",
            Topic::Diagnostics => "/diagnostics",
            Topic::Foxglove => FOXGLOVE_TOPIC,
            Topic::Checkpoint => "/checkpoint",
            Topic::Stop => "/stop",
        }
    }

    /// The topic of a name, if chanmix writes it.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The JSON Schema of the channel (the files in `schemas/`).
    pub fn schema(self) -> &'static str {
        match self {
            Topic::Particles => include_str!("../../schemas/particles.json"),
            Topic::Tracers => include_str!("../../schemas/tracers.json"),
            Topic::Slices => include_str!("../../schemas/slices.json"),
            Topic::Diagnostics => include_str!("../../schemas/diagnostics.json"),
            Topic::Foxglove => FOXGLOVE_SCHEMA,
            Topic::Checkpoint => include_str!("../../schemas/checkpoint.json"),
            Topic::Stop => include_str!("../../schemas/stop.json"),
        }
    }

    /// The schema's name.
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::Particles => "chanmix.Particles",
            Topic::Tracers => "chanmix.Tracers",
            Topic::Slices => "chanmix.Slices",
            Topic::Diagnostics => "chanmix.Diagnostics",
            Topic::Foxglove => "foxglove.PointCloud",
            Topic::Checkpoint => "chanmix.Checkpoint",
            Topic::Stop => "chanmix.Stop",
        }
    }

    /// The channel's message encoding: MessagePack for chanmix's own
    /// channels (compact, exact floats), JSON for the Foxglove channel
    /// (what Foxglove reads with a `jsonschema` schema).
    pub fn message_encoding(self) -> &'static str {
        match self {
            Topic::Foxglove => "json",
            _ => "msgpack",
        }
    }

    /// The step of a message of this topic from its payload (every message
    /// carries it), `None` if it has none.
    pub fn step_of(self, data: &[u8]) -> Option<u64> {
        match self {
            Topic::Foxglove => json_step(data),
            _ => message_step(data),
        }
    }

    /// Whether a resume can start at a message of this topic (the writer
    /// ends the chunk and fsyncs after each).
    pub fn is_resume_point(self) -> bool {
        matches!(self, Topic::Checkpoint | Topic::Stop)
    }
}

impl std::fmt::Display for Topic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

fn flatten<const D: usize>(v: &[Vector<D>]) -> Vec<f64> {
    let mut out = Vec::with_capacity(v.len() * D);
    for x in v {
        out.extend(x.iter().copied());
    }
    out
}

fn unflatten<const D: usize>(
    v: &[f64],
    n: usize,
    field: &str,
    step: u64,
) -> Result<Vec<Vector<D>>, MessageError> {
    if v.len() != n * D {
        return Err(damaged(
            step,
            format!("{field} has {} values, expected {n} x {D}", v.len()),
        ));
    }
    Ok(v.chunks_exact(D)
        .map(Vector::<D>::from_column_slice)
        .collect())
}

/// `/particles`: one frame of all particles.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ParticlesMsg {
    /// Step.
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    /// Particle ids.
    pub id: Vec<u64>,
    /// Species (1 or 2).
    pub species: Vec<u8>,
    /// Assigned tracer index.
    pub tracer: Vec<u32>,
    /// Positions, n x D [m].
    pub pos: Vec<f64>,
    /// Velocities, n x D [m/s].
    pub vel: Vec<f64>,
    /// First step whose state held the particle (0: the initial fill).
    pub entry_step: Vec<u64>,
    /// Entry positions, n x D [m].
    pub entry_pos: Vec<f64>,
    /// Side-boundary reflections since entry.
    pub reflections: Vec<u32>,
}

impl ParticlesMsg {
    /// A frame of the (canonical) state.
    pub fn of<const D: usize>(st: &State<D>, dt: f64) -> Self {
        let p = &st.particles;
        ParticlesMsg {
            step: st.step,
            time: st.step as f64 * dt,
            id: p.id.clone(),
            species: p.species.clone(),
            tracer: p.tracer.clone(),
            pos: flatten(&p.pos),
            vel: flatten(&p.vel),
            entry_step: p.entry_step.clone(),
            entry_pos: flatten(&p.entry_pos),
            reflections: p.reflections.clone(),
        }
    }
}

/// `/tracers`: the tracer pool.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TracersMsg {
    /// Step.
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    /// chi = ln(eps/<eps>) per tracer.
    pub chi: Vec<f64>,
    /// Accelerations, n x D [m/s^2].
    pub acc: Vec<f64>,
    /// Velocities, n x D [m/s].
    pub vel: Vec<f64>,
}

impl TracersMsg {
    /// A frame of the tracer pool.
    pub fn of<const D: usize>(st: &State<D>, dt: f64) -> Self {
        let t = &st.tracers;
        TracersMsg {
            step: st.step,
            time: st.step as f64 * dt,
            chi: t.chi.clone(),
            acc: flatten(&t.acc),
            vel: flatten(&t.vel),
        }
    }
}

/// `/slices`: counts per species on the base grid, summed over `samples`
/// samples taken every `sample_every` steps in (first_step - sample_every .. step].
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SlicesMsg {
    /// Step at the end of the window.
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    /// Dimension.
    pub dim: u32,
    /// Boxes along x, y[, z].
    pub grid: Vec<u32>,
    /// Box lengths Lx, Ly[, Lz] [m].
    pub lengths: Vec<f64>,
    /// First sampled step of the window.
    pub first_step: u64,
    /// Steps between samples.
    pub sample_every: u64,
    /// Number of samples summed.
    pub samples: u32,
    /// Summed counts of species 1 per box, box index ix + nx (iy + ny iz).
    pub counts1: Vec<u32>,
    /// Summed counts of species 2 per box.
    pub counts2: Vec<u32>,
}

/// `/diagnostics`: per-window diagnostics.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DiagnosticsMsg {
    /// Step.
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    /// Particles of species 1 and 2.
    pub species: Vec<u64>,
    /// Particles inserted so far.
    pub inserted: u64,
    /// Particles removed so far.
    pub removed: u64,
    /// Side-wall reflections so far.
    pub wall_hits: u64,
    /// Insertion attempts that found no room so far.
    pub insert_failures: u64,
    /// Touching pairs now.
    pub contacts: u64,
    /// Touching pair-steps so far.
    pub contact_pair_steps: u64,
    /// Largest overlap so far [m].
    pub overlap_max: f64,
    /// Mean overlap over all contact pair-steps so far [m].
    pub overlap_mean: f64,
    /// Kinetic energy [J].
    pub kinetic_energy: f64,
    /// State hash.
    pub state_hash: String,
}

impl From<&Diagnostics> for DiagnosticsMsg {
    fn from(d: &Diagnostics) -> Self {
        let c = &d.counters;
        DiagnosticsMsg {
            step: d.step,
            time: d.time,
            species: d.species.to_vec(),
            inserted: c.inserted,
            removed: c.removed,
            wall_hits: c.wall_hits,
            insert_failures: c.insert_failures,
            contacts: c.contacts_now,
            contact_pair_steps: c.contact_pair_steps,
            overlap_max: c.overlap_max(),
            overlap_mean: c.overlap_mean(),
            kinetic_energy: d.kinetic_energy,
            state_hash: d.state_hash.clone(),
        }
    }
}

/// Counters on the wire (u128 split in two u64 words, which MessagePack can carry).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CountersWire {
    /// See `Counters`.
    pub inserted: u64,
    /// See `Counters`.
    pub removed: u64,
    /// See `Counters`.
    pub wall_hits: u64,
    /// See `Counters`.
    pub insert_failures: u64,
    /// See `Counters`.
    pub contact_pair_steps: u64,
    /// High and low 64-bit words of `Counters::overlap_sum_fixed`.
    pub overlap_sum_fixed: Vec<u64>,
    /// See `Counters`.
    pub contacts_now: u64,
    /// See `Counters`.
    pub overlap_max_bits: u64,
}

/// `/checkpoint`: the complete state.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CheckpointMsg {
    /// Recording format version.
    pub format_version: u32,
    /// State layout version.
    pub state_version: u32,
    /// BLAKE3 of the run configuration.
    pub config_hash: String,
    /// Dimension.
    pub dim: u32,
    /// Step.
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    /// State hash (`State::hash_hex`), checked on load.
    pub state_hash: String,
    /// Inflow accumulator.
    pub inflow_debt: f64,
    /// Next particle id.
    pub next_id: u64,
    /// Counters.
    pub counters: CountersWire,
    /// Particle ids.
    pub id: Vec<u64>,
    /// Species.
    pub species: Vec<u8>,
    /// Tracer indices.
    pub tracer: Vec<u32>,
    /// Positions n x D.
    pub pos: Vec<f64>,
    /// Velocities n x D.
    pub vel: Vec<f64>,
    /// Accelerations n x D.
    pub acc: Vec<f64>,
    /// Entry steps (see `Particles::entry_step`).
    pub entry_step: Vec<u64>,
    /// Entry positions n x D.
    pub entry_pos: Vec<f64>,
    /// Side-boundary reflections since entry.
    pub reflections: Vec<u32>,
    /// Tracer steps taken.
    pub tracer_steps: u64,
    /// Tracer chi.
    pub tracer_chi: Vec<f64>,
    /// Tracer accelerations n_t x D.
    pub tracer_acc: Vec<f64>,
    /// Tracer velocities n_t x D.
    pub tracer_vel: Vec<f64>,
}

impl CheckpointMsg {
    /// A checkpoint of the (canonical) state.
    pub fn of<const D: usize>(st: &State<D>, dt: f64, config_hash: &str) -> Self {
        let c = &st.counters;
        let p = &st.particles;
        CheckpointMsg {
            format_version: FORMAT_VERSION,
            state_version: crate::sim::state::STATE_FORMAT_VERSION,
            config_hash: config_hash.to_string(),
            dim: D as u32,
            step: st.step,
            time: st.step as f64 * dt,
            state_hash: st.hash_hex(),
            inflow_debt: st.inflow_debt,
            next_id: st.next_id,
            counters: CountersWire {
                inserted: c.inserted,
                removed: c.removed,
                wall_hits: c.wall_hits,
                insert_failures: c.insert_failures,
                contact_pair_steps: c.contact_pair_steps,
                overlap_sum_fixed: vec![
                    (c.overlap_sum_fixed >> 64) as u64,
                    c.overlap_sum_fixed as u64,
                ],
                contacts_now: c.contacts_now,
                overlap_max_bits: c.overlap_max_bits,
            },
            id: p.id.clone(),
            species: p.species.clone(),
            tracer: p.tracer.clone(),
            pos: flatten(&p.pos),
            vel: flatten(&p.vel),
            acc: flatten(&p.acc),
            entry_step: p.entry_step.clone(),
            entry_pos: flatten(&p.entry_pos),
            reflections: p.reflections.clone(),
            tracer_steps: st.tracers.steps,
            tracer_chi: st.tracers.chi.clone(),
            tracer_acc: flatten(&st.tracers.acc),
            tracer_vel: flatten(&st.tracers.vel),
        }
    }

    /// Rebuilds the state, checking every length and the state hash.
    pub fn to_state<const D: usize>(&self) -> Result<State<D>, MessageError> {
        let step = self.step;
        if self.dim as usize != D {
            return Err(damaged(
                step,
                format!("the checkpoint is {}D, the run {D}D", self.dim),
            ));
        }
        let n = self.id.len();
        if self.species.len() != n
            || self.tracer.len() != n
            || self.entry_step.len() != n
            || self.reflections.len() != n
        {
            return Err(damaged(
                step,
                format!(
                    "arrays disagree: {} ids, {} species, {} tracers, {} entry steps, {} reflection counts",
                    n,
                    self.species.len(),
                    self.tracer.len(),
                    self.entry_step.len(),
                    self.reflections.len()
                ),
            ));
        }
        let nt = self.tracer_chi.len();
        if self.counters.overlap_sum_fixed.len() != 2 {
            return Err(damaged(
                step,
                "counters.overlap_sum_fixed must have 2 words",
            ));
        }
        let c = &self.counters;
        let st = State {
            step,
            particles: Particles {
                id: self.id.clone(),
                species: self.species.clone(),
                tracer: self.tracer.clone(),
                pos: unflatten::<D>(&self.pos, n, "pos", step)?,
                vel: unflatten::<D>(&self.vel, n, "vel", step)?,
                acc: unflatten::<D>(&self.acc, n, "acc", step)?,
                entry_step: self.entry_step.clone(),
                entry_pos: unflatten::<D>(&self.entry_pos, n, "entry_pos", step)?,
                reflections: self.reflections.clone(),
            },
            tracers: TracerPool {
                chi: self.tracer_chi.clone(),
                acc: unflatten::<D>(&self.tracer_acc, nt, "tracer_acc", step)?,
                vel: unflatten::<D>(&self.tracer_vel, nt, "tracer_vel", step)?,
                steps: self.tracer_steps,
            },
            inflow_debt: self.inflow_debt,
            next_id: self.next_id,
            counters: Counters {
                inserted: c.inserted,
                removed: c.removed,
                wall_hits: c.wall_hits,
                insert_failures: c.insert_failures,
                contact_pair_steps: c.contact_pair_steps,
                overlap_sum_fixed: ((c.overlap_sum_fixed[0] as u128) << 64)
                    | c.overlap_sum_fixed[1] as u128,
                contacts_now: c.contacts_now,
                overlap_max_bits: c.overlap_max_bits,
            },
        };
        let h = st.hash_hex();
        if h != self.state_hash {
            return Err(damaged(
                step,
                format!(
                    "the state is damaged: it hashes to {h}, recorded {}",
                    self.state_hash
                ),
            ));
        }
        Ok(st)
    }

    /// The simulation this checkpoint continues: checkpoint -> state ->
    /// simulation, with the run's constants compiled from `cfg`. Every
    /// re-simulation (resume, replay, analysis) starts here.
    pub fn to_sim(&self, cfg: &RunConfig) -> Result<AnySim, MessageError> {
        crate::with_dim!(cfg.dim(), D => {
            let state = self.to_state::<D>()?;
            Ok(Simulation::from_state(Setup::<D>::new(cfg), state).into())
        })
    }
}

impl CheckpointMsg {
    /// How this checkpoint differs from what `cfg` and this chanmix would
    /// write (format and state versions, config hash); empty if it belongs.
    pub fn problems(&self, cfg: &RunConfig) -> Vec<String> {
        let mut problems = Vec::new();
        if self.format_version != FORMAT_VERSION {
            problems.push(format!(
                "format_version: checkpoint {} vs this chanmix {FORMAT_VERSION}",
                self.format_version
            ));
        }
        let sv = crate::sim::state::STATE_FORMAT_VERSION;
        if self.state_version != sv {
            problems.push(format!(
                "state_version: checkpoint {} vs this chanmix {sv}",
                self.state_version
            ));
        }
        let h = cfg.hash_hex();
        if self.config_hash != h {
            problems.push(format!(
                "config_hash: checkpoint {} vs config {h}",
                self.config_hash
            ));
        }
        problems
    }
}

fn damaged(step: u64, detail: impl std::fmt::Display) -> MessageError {
    MessageError::new(Topic::Checkpoint.name(), Some(step), detail)
}

/// The half-filled `/slices` window of an observer: the base-grid counts
/// summed since the last window closed. Part of a `/stop` message, so that
/// a run stopped between windows continues with the same sums.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct WindowWire {
    /// First sampled step of the open window (0 if none sampled yet).
    pub first_step: u64,
    /// Samples summed so far.
    pub samples: u32,
    /// Summed counts of species 1 per base-grid box.
    pub counts1: Vec<u32>,
    /// Summed counts of species 2 per base-grid box.
    pub counts2: Vec<u32>,
}

/// `/stop`: a run stopped on request (signal, wall-time limit) at `step`,
/// off the checkpoint cadence: the full state there and the observer's open
/// window, so that a resume from it writes exactly what the uninterrupted
/// run would have written. A resume drops this message.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct StopMsg {
    /// Step at which the run stopped.
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    /// Why it stopped, e.g. `SIGTERM` or `wall-time limit`.
    pub reason: String,
    /// The complete state at `step`.
    pub checkpoint: CheckpointMsg,
    /// The observer's open `/slices` window.
    pub window: WindowWire,
}

/// Encodes a message as MessagePack with named fields.
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    rmp_serde::to_vec_named(msg).expect("wire types serialise")
}

/// Decodes a MessagePack message.
pub fn decode<'a, T: Deserialize<'a>>(data: &'a [u8]) -> Result<T, rmp_serde::decode::Error> {
    rmp_serde::from_slice(data)
}

/// Step of a MessagePack message from its payload (every wire type starts
/// with `step`); [`Topic::step_of`] reads any topic's.
pub fn message_step(data: &[u8]) -> Option<u64> {
    #[derive(serde::Deserialize)]
    struct S {
        step: u64,
    }
    decode::<S>(data).ok().map(|s| s.step)
}

/// The topic of the optional Foxglove channel ([`super::foxglove`] writes
/// its payloads); defined here, with every other topic's name.
pub const FOXGLOVE_TOPIC: &str = "/foxglove/particles";

/// Foxglove's JSON Schema of `foxglove.PointCloud` (from `@foxglove/schemas`),
/// the schema of [`FOXGLOVE_TOPIC`].
pub const FOXGLOVE_SCHEMA: &str = include_str!("../../schemas/foxglove/PointCloud.json");

/// The step of a JSON message (its `step` field): the Foxglove channel's.
pub fn json_step(data: &[u8]) -> Option<u64> {
    #[derive(serde::Deserialize)]
    struct S {
        step: u64,
    }
    serde_json::from_slice::<S>(data).ok().map(|s| s.step)
}

/// Simulated time of a step in integer nanoseconds: every message's
/// log_time, and the Foxglove channel's timestamps.
pub fn log_time(step: u64, dt: f64) -> u64 {
    (step as f64 * dt * 1e9).round() as u64
}
