//! What a decoded message must satisfy before anything uses it.
//!
//! A chunk's CRC says its bytes are the bytes that were written, not that
//! they were written by chanmix: a file re-encoded by another tool has valid
//! CRCs whatever its messages hold. So every message is checked against its
//! channel's invariants, from the recording's verified identity: array
//! lengths against the particle count, the dimension, the base grid and the
//! tracer pool; species in {1, 2}; particle ids increasing; finite values;
//! the time equal to step x dt. A violation is a [`MessageError`] naming the
//! channel, the step and the field.

use super::wire::{
    CheckpointMsg, DiagnosticsMsg, ParticlesMsg, SlicesMsg, StopMsg, Topic, TracersMsg, WindowWire,
};
use super::Recorded;
use crate::config::{Cadences, RunConfig};
use crate::error::{MessageError, PayloadError};

/// What the messages of one recording must look like (from its config).
#[derive(Clone, Debug, PartialEq)]
pub struct Expect {
    /// Dimension.
    pub dim: usize,
    /// DEM step [s].
    pub dt: f64,
    /// Base grid (one entry per axis).
    pub grid: Vec<u32>,
    /// Boxes of the base grid.
    pub boxes: usize,
    /// Box lengths [m].
    pub lengths: Vec<f64>,
    /// Tracers in the pool (0 without the stochastic velocity).
    pub pool: usize,
    /// The recording cadences in steps.
    pub cadences: Cadences,
    /// Hash of the configuration.
    pub config_hash: String,
    /// The most particles a state of this box may hold (see
    /// [`max_particles`]): what bounds a decoded array before it is
    /// allocated.
    pub max_particles: usize,
}

/// How many times the particles that would fill the box entirely (box
/// measure / particle measure) a state may hold. Contacts keep a real
/// state below about one such filling, and a contact-free run's count
/// fluctuates about rho_v <= 0.55 of it; 8 leaves room for any real run
/// while keeping a forged array length from allocating more than a few
/// times the largest real frame.
pub const FILLINGS: f64 = 8.0;

/// The most particles a state of `cfg` may hold: [`FILLINGS`] times the
/// box measure over the particle measure, plus a margin for tiny boxes.
pub fn max_particles(cfg: &RunConfig) -> usize {
    let fill =
        cfg.box_measure() / crate::math::particle_measure(cfg.dim().n(), cfg.material.radius);
    // `as` saturates: a box too large to count in usize is bounded by the
    // chunk limit instead.
    ((FILLINGS * fill).ceil() as usize).saturating_add(1024)
}

/// Arrays a message may hold beside its per-particle, per-tracer and
/// per-box ones (species counts, grid, lengths, the overlap sum's words).
const SMALL_ARRAY: usize = 16;

/// Entries a msgpack map may have: every wire type has fewer than 32 fields.
const MAP_LIMIT: usize = 64;

/// Nesting a msgpack payload may have: a `/stop` holds a checkpoint that
/// holds the counters (depth 3).
const DEPTH_LIMIT: usize = 8;

/// The writer's target chunk size (see `writer`): a chunk ends once it
/// passes it, so it holds at most this plus one message.
pub const WRITER_CHUNK: u64 = 8 * 1024 * 1024;

impl Expect {
    /// The expectations of a validated configuration.
    pub fn of(cfg: &RunConfig) -> Result<Self, crate::error::ConfigError> {
        let dim = cfg.dim().n();
        let grid: Vec<u32> = cfg.record.grid.iter().take(dim).copied().collect();
        Ok(Expect {
            dim,
            dt: cfg.numerics.dt,
            boxes: grid.iter().map(|&g| g as usize).product(),
            grid,
            lengths: cfg.domain.lengths(),
            pool: if cfg.turbulence.enabled {
                cfg.pool_size()
            } else {
                0
            },
            cadences: cfg.cadences()?,
            config_hash: cfg.hash_hex(),
            max_particles: max_particles(cfg),
        })
    }

    /// The longest array a message of `t` may hold: N x D for particle
    /// arrays, the pool x D for tracer arrays, the boxes of the base grid
    /// for counts. Checked on the encoded payload before decoding
    /// ([`bounded`]), so that a forged length cannot make the decoder
    /// allocate what no real message holds.
    pub fn array_limit(&self, t: Topic) -> usize {
        let particles = self.max_particles.saturating_mul(self.dim);
        let tracers = self.pool.saturating_mul(self.dim);
        let longest = match t {
            Topic::Particles => particles,
            Topic::Tracers => tracers,
            Topic::Slices => self.boxes,
            Topic::Diagnostics => 0,
            Topic::Checkpoint => particles.max(tracers),
            Topic::Stop => particles.max(tracers).max(self.boxes),
            // JSON, checked by `foxglove::check`, whose arrays are strings.
            Topic::Foxglove => usize::MAX,
        };
        longest.max(SMALL_ARRAY)
    }

    /// The most bytes one message may take: a checkpoint's per-particle
    /// and per-tracer arrays at their widest msgpack encoding (9 bytes an
    /// f64 or u64), a `/stop`'s window, and room for the rest.
    pub fn message_limit(&self) -> u64 {
        let d = self.dim as u64;
        let per_particle = 9 + 2 + 5 + 9 + 5 + 4 * d * 9;
        let per_tracer = 9 + 2 * d * 9;
        (self.max_particles as u64)
            .saturating_mul(per_particle)
            .saturating_add((self.pool as u64).saturating_mul(per_tracer))
            .saturating_add((self.boxes as u64).saturating_mul(2 * 5))
            .saturating_add(1 << 16)
    }

    /// The largest decompressed chunk a recording of this configuration
    /// may have: the writer's chunk size plus one message (doubled, and a
    /// MiB for schemas and channels). A chunk that claims more is refused
    /// before it is decompressed.
    pub fn chunk_limit(&self) -> u64 {
        let limit =
            (2 * WRITER_CHUNK + (1 << 20)).saturating_add(self.message_limit().saturating_mul(2));
        limit.min(super::reader::RECORD_LIMIT)
    }
}

/// Checks a msgpack payload's container headers before it is decoded:
/// no array longer than `max_array`, no map with more than a wire type's
/// fields, no deeper nesting than a wire type's. Walks the headers without
/// allocating, so a payload of a billion one-byte zeros claimed as one
/// array is refused at its header. The first violation, in words.
pub fn bounded(data: &[u8], max_array: usize) -> Result<(), PayloadError> {
    walk(data, max_array).map(drop)
}

/// The longest array of a msgpack payload (after [`bounded`]'s checks with
/// `max_array`).
pub fn longest_array(data: &[u8], max_array: usize) -> Result<usize, PayloadError> {
    walk(data, max_array)
}

fn walk(data: &[u8], max_array: usize) -> Result<usize, PayloadError> {
    /// What a value's header says: entries of an array or map that
    /// follow, and bytes to skip after the header.
    enum Head {
        Array(u64),
        Map(u64),
        Skip(u64),
    }
    let short = || PayloadError::Short;
    // A big-endian length of `n` bytes at `p`.
    let be = |p: usize, n: usize| -> Result<u64, PayloadError> {
        let b = data.get(p..p + n).ok_or_else(short)?;
        Ok(b.iter().fold(0u64, |a, &x| (a << 8) | x as u64))
    };
    let mut p = 0usize;
    // Values still to read at each open level.
    let mut open: Vec<u64> = vec![1];
    let mut longest = 0usize;
    while let Some(left) = open.last_mut() {
        if *left == 0 {
            open.pop();
            continue;
        }
        *left -= 1;
        let b = *data.get(p).ok_or_else(short)?;
        p += 1;
        let head = match b {
            0x00..=0x7f | 0xe0..=0xff | 0xc0 | 0xc2 | 0xc3 => Head::Skip(0),
            0x80..=0x8f => Head::Map((b & 0x0f) as u64),
            0x90..=0x9f => Head::Array((b & 0x0f) as u64),
            0xa0..=0xbf => Head::Skip((b & 0x1f) as u64),
            0xc4 | 0xd9 => Head::Skip(be(p, 1)? + 1),
            0xc5 | 0xda => Head::Skip(be(p, 2)? + 2),
            0xc6 | 0xdb => Head::Skip(be(p, 4)? + 4),
            0xc7 => Head::Skip(be(p, 1)? + 2),
            0xc8 => Head::Skip(be(p, 2)? + 3),
            0xc9 => Head::Skip(be(p, 4)? + 5),
            0xcc | 0xd0 => Head::Skip(1),
            0xcd | 0xd1 => Head::Skip(2),
            0xca | 0xce | 0xd2 => Head::Skip(4),
            0xcb | 0xcf | 0xd3 => Head::Skip(8),
            0xd4 => Head::Skip(2),
            0xd5 => Head::Skip(3),
            0xd6 => Head::Skip(5),
            0xd7 => Head::Skip(9),
            0xd8 => Head::Skip(17),
            0xdc => Head::Array(be(p, 2)?),
            0xdd => Head::Array(be(p, 4)?),
            0xde => Head::Map(be(p, 2)?),
            0xdf => Head::Map(be(p, 4)?),
            0xc1 => return Err(PayloadError::NotMsgpack),
        };
        let entries = match head {
            Head::Skip(n) => {
                if n > (data.len() - p) as u64 {
                    return Err(short());
                }
                p += n as usize;
                continue;
            }
            Head::Array(n) => {
                p += if b >= 0xdc { 2 << (b - 0xdc) } else { 0 };
                if n > max_array as u64 {
                    return Err(PayloadError::LongArray {
                        entries: n,
                        limit: max_array,
                    });
                }
                longest = longest.max(n as usize);
                n
            }
            Head::Map(n) => {
                p += if b >= 0xde { 2 << (b - 0xde) } else { 0 };
                if n > MAP_LIMIT as u64 {
                    return Err(PayloadError::LongMap {
                        entries: n,
                        limit: MAP_LIMIT,
                    });
                }
                2 * n
            }
        };
        if open.len() > DEPTH_LIMIT {
            return Err(PayloadError::Deep { limit: DEPTH_LIMIT });
        }
        open.push(entries);
    }
    Ok(longest)
}

/// Checks a message's content against its channel's invariants, whatever
/// its channel: the one check that every reader which calls a file whole
/// (`info` and the study's scan, `analyze`'s first pass, `recover`) makes
/// on every message.
pub fn check_message(m: &Recorded, e: &Expect) -> Result<(), MessageError> {
    match m.topic {
        Topic::Particles => m.decode_checked::<ParticlesMsg>(e).map(drop),
        Topic::Tracers => m.decode_checked::<TracersMsg>(e).map(drop),
        Topic::Slices => m.decode_checked::<SlicesMsg>(e).map(drop),
        Topic::Diagnostics => m.decode_checked::<DiagnosticsMsg>(e).map(drop),
        Topic::Checkpoint => m.decode_checked::<CheckpointMsg>(e).map(drop),
        Topic::Stop => m.decode_checked::<StopMsg>(e).map(drop),
        Topic::Foxglove => super::foxglove::check(&m.data, e.dt, e.dim),
    }
}

impl Expect {
    /// The first way in which `new` (the expectations of a configuration a
    /// forced resume would continue with) changes what the recording's
    /// messages are indexed and sized by, as the error to refuse it with:
    /// the step dt (log_time = step x dt), the box (and so the dimension),
    /// the base grid of `/slices` and its sampling cadence, and the tracer
    /// pool that every checkpoint
    /// and `/tracers` frame holds. A recording with two of any of these could
    /// be neither read back nor analysed as one run; `--force` changes
    /// physics, not these.
    pub fn unchangeable(&self, new: &Expect) -> Option<crate::error::OutOfRange> {
        use crate::error::{num, OutOfRange};
        let list = |v: &[f64]| v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(" x ");
        let why = "a resume, even with --force, must keep what the recording's messages are indexed and sized by; record a new run for another value";
        if new.dt != self.dt {
            return Some(OutOfRange::new(
                "numerics.dt",
                num(new.dt),
                format!("the recording's steps are {} s: {why}", num(self.dt)),
            ));
        }
        if new.lengths != self.lengths {
            return Some(OutOfRange::new(
                "domain",
                format!("{} m", list(&new.lengths)),
                format!("the recording's box is {} m: {why}", list(&self.lengths)),
            ));
        }
        if new.grid != self.grid {
            return Some(OutOfRange::new(
                "record.grid",
                format!("{:?}", new.grid),
                format!("the recording's base grid is {:?}: {why}", self.grid),
            ));
        }
        if new.cadences.sample_every != self.cadences.sample_every {
            return Some(OutOfRange::new(
                "record.sample_every",
                format!("{} steps", new.cadences.sample_every),
                format!(
                    "the recording's /slices sum samples taken every {} steps, and the analysis combines them as one series: {why}",
                    self.cadences.sample_every
                ),
            ));
        }
        if new.pool != self.pool {
            return Some(OutOfRange::new(
                "turbulence.pool_size",
                new.pool,
                format!(
                    "the recording's tracer pool has {} tracers (its size follows turbulence.enabled, particles.volume_fraction and the box unless turbulence.pool_size is set): {why}",
                    self.pool
                ),
            ));
        }
        None
    }
}

/// A wire type that can be checked against its channel's invariants.
pub trait Invariants {
    /// The channel.
    const TOPIC: Topic;
    /// The message's step.
    fn step(&self) -> u64;
    /// Its time field [s].
    fn time(&self) -> f64;
    /// The first violated invariant, naming the field.
    fn violation(&self, e: &Expect) -> Option<String>;

    /// Checks the invariants and the time (= step x dt, as written).
    fn check(&self, e: &Expect) -> Result<(), MessageError> {
        let step = self.step();
        let detail = if self.time().to_bits() != (step as f64 * e.dt).to_bits() {
            Some(format!(
                "time = {:e} s, but step {step} x dt = {:e} s",
                self.time(),
                step as f64 * e.dt
            ))
        } else {
            self.violation(e)
        };
        match detail {
            Some(d) => Err(MessageError::new(Self::TOPIC.name(), Some(step), d)),
            None => Ok(()),
        }
    }
}

/// The channel, step and time of a wire type (each has `step` and `time`).
macro_rules! head {
    ($topic:expr) => {
        const TOPIC: Topic = $topic;
        fn step(&self) -> u64 {
            self.step
        }
        fn time(&self) -> f64 {
            self.time
        }
    };
}

/// `name` has `len` entries, `want` expected.
fn len_is(name: &str, len: usize, want: usize) -> Option<String> {
    (len != want).then(|| format!("{name} has {len} entries, expected {want}"))
}

/// The first non-finite value of `name`.
fn finite(name: &str, v: &[f64]) -> Option<String> {
    v.iter()
        .position(|x| !x.is_finite())
        .map(|k| format!("{name}[{k}] = {} is not finite", v[k]))
}

/// The per-particle arrays of a frame or checkpoint.
struct ParticleArrays<'a> {
    step: u64,
    id: &'a [u64],
    species: &'a [u8],
    tracer: &'a [u32],
    entry_step: &'a [u64],
    reflections: &'a [u32],
}

/// Particle arrays: lengths, species, increasing ids, tracer indices,
/// entry steps not after the message's step.
fn particles(e: &Expect, a: ParticleArrays<'_>, vectors: &[(&str, &[f64])]) -> Option<String> {
    let ParticleArrays {
        step,
        id,
        species,
        tracer,
        entry_step,
        reflections,
    } = a;
    let n = id.len();
    len_is("species", species.len(), n)
        .or_else(|| len_is("tracer", tracer.len(), n))
        .or_else(|| len_is("entry_step", entry_step.len(), n))
        .or_else(|| len_is("reflections", reflections.len(), n))
        .or_else(|| {
            entry_step.iter().position(|&s| s > step).map(|k| {
                format!(
                    "entry_step[{k}] = {} is after the message's step {step}",
                    entry_step[k]
                )
            })
        })
        .or_else(|| {
            vectors
                .iter()
                .find_map(|(name, v)| len_is(name, v.len(), n * e.dim).or_else(|| finite(name, v)))
        })
        .or_else(|| {
            species
                .iter()
                .position(|&s| s != 1 && s != 2)
                .map(|k| format!("species[{k}] = {}, must be 1 or 2", species[k]))
        })
        .or_else(|| {
            id.windows(2).position(|w| w[0] >= w[1]).map(|k| {
                format!(
                    "ids not increasing: id[{k}] = {}, id[{}] = {}",
                    id[k],
                    k + 1,
                    id[k + 1]
                )
            })
        })
        .or_else(|| {
            let limit = e.pool.max(1) as u32;
            tracer.iter().position(|&t| t >= limit).map(|k| {
                format!(
                    "tracer[{k}] = {}, the pool has {} tracers",
                    tracer[k], e.pool
                )
            })
        })
}

/// Borrows the particle arrays of a message that names them as
/// `ParticlesMsg` and `CheckpointMsg` both do, so the two checks cannot
/// pass different arrays to [`particles`].
macro_rules! particle_arrays {
    ($m:expr) => {
        ParticleArrays {
            step: $m.step,
            id: &$m.id,
            species: &$m.species,
            tracer: &$m.tracer,
            entry_step: &$m.entry_step,
            reflections: &$m.reflections,
        }
    };
}

/// The tracer pool's chi (one per tracer), acceleration and velocity (dim
/// per tracer): lengths first, then finiteness, in that order, so a
/// `/tracers` frame and a checkpoint report the same fault the same way.
fn tracer_pool(e: &Expect, names: [&str; 3], arrays: [&[f64]; 3]) -> Option<String> {
    let per = [1, e.dim, e.dim];
    (0..3)
        .find_map(|k| len_is(names[k], arrays[k].len(), e.pool * per[k]))
        .or_else(|| (0..3).find_map(|k| finite(names[k], arrays[k])))
}

impl Invariants for ParticlesMsg {
    head!(Topic::Particles);
    fn violation(&self, e: &Expect) -> Option<String> {
        particles(
            e,
            particle_arrays!(self),
            &[
                ("pos", &self.pos),
                ("vel", &self.vel),
                ("entry_pos", &self.entry_pos),
            ],
        )
    }
}

impl Invariants for TracersMsg {
    head!(Topic::Tracers);
    fn violation(&self, e: &Expect) -> Option<String> {
        tracer_pool(e, ["chi", "acc", "vel"], [&self.chi, &self.acc, &self.vel])
    }
}

impl Invariants for SlicesMsg {
    head!(Topic::Slices);
    fn violation(&self, e: &Expect) -> Option<String> {
        let c = &e.cadences;
        let max_samples = c.slice_window / c.sample_every;
        if self.dim as usize != e.dim {
            return Some(format!("dim = {}, the recording is {}D", self.dim, e.dim));
        }
        if self.grid != e.grid {
            return Some(format!(
                "grid = {:?}, the config says {:?}",
                self.grid, e.grid
            ));
        }
        if self.lengths != e.lengths {
            return Some(format!(
                "lengths = {:?} m, the config says {:?} m",
                self.lengths, e.lengths
            ));
        }
        if self.sample_every != c.sample_every {
            return Some(format!(
                "sample_every = {}, the config says {}",
                self.sample_every, c.sample_every
            ));
        }
        if self.samples as u64 > max_samples {
            return Some(format!(
                "samples = {}, a window of {} steps holds at most {max_samples}",
                self.samples, c.slice_window
            ));
        }
        if self.samples > 0
            && (self.first_step > self.step || self.step - self.first_step >= c.slice_window)
        {
            return Some(format!(
                "first_step = {} is not in the window ending at step {}",
                self.first_step, self.step
            ));
        }
        len_is("counts1", self.counts1.len(), e.boxes)
            .or_else(|| len_is("counts2", self.counts2.len(), e.boxes))
    }
}

impl Invariants for DiagnosticsMsg {
    head!(Topic::Diagnostics);
    fn violation(&self, _e: &Expect) -> Option<String> {
        len_is("species", self.species.len(), 2).or_else(|| {
            finite(
                "kinetic_energy, overlap_max, overlap_mean",
                &[self.kinetic_energy, self.overlap_max, self.overlap_mean],
            )
        })
    }
}

impl Invariants for CheckpointMsg {
    head!(Topic::Checkpoint);
    fn violation(&self, e: &Expect) -> Option<String> {
        if self.dim as usize != e.dim {
            return Some(format!("dim = {}, the recording is {}D", self.dim, e.dim));
        }
        particles(
            e,
            particle_arrays!(self),
            &[
                ("pos", &self.pos),
                ("vel", &self.vel),
                ("acc", &self.acc),
                ("entry_pos", &self.entry_pos),
            ],
        )
        .or_else(|| {
            tracer_pool(
                e,
                ["tracer_chi", "tracer_acc", "tracer_vel"],
                [&self.tracer_chi, &self.tracer_acc, &self.tracer_vel],
            )
        })
        .or_else(|| finite("inflow_debt", &[self.inflow_debt]))
        .or_else(|| {
            finite(
                "counters.overlap_max_bits",
                &[f64::from_bits(self.counters.overlap_max_bits)],
            )
        })
        .or_else(|| {
            len_is(
                "counters.overlap_sum_fixed",
                self.counters.overlap_sum_fixed.len(),
                2,
            )
        })
        .or_else(|| {
            self.id
                .last()
                .filter(|&&last| last >= self.next_id)
                .map(|last| format!("next_id = {} is not above the last id {last}", self.next_id))
        })
        .or_else(|| self.hash_violation())
    }
}

impl CheckpointMsg {
    /// The state's arrays against its recorded `state_hash` (after the
    /// lengths were checked): part of a checkpoint's invariants, so that
    /// every checked read of a checkpoint or of a `/stop`'s state (which
    /// resume continues from) refuses a damaged state, not only a resume.
    fn hash_violation(&self) -> Option<String> {
        let state = match self.dim {
            2 => self.to_state::<2>().map(drop),
            3 => self.to_state::<3>().map(drop),
            d => return Some(format!("dim = {d}, must be 2 or 3")),
        };
        state.err().map(|e| e.detail)
    }
}

impl Invariants for StopMsg {
    head!(Topic::Stop);
    fn violation(&self, e: &Expect) -> Option<String> {
        if self.checkpoint.step != self.step {
            return Some(format!(
                "checkpoint.step = {}, the stop is at step {}",
                self.checkpoint.step, self.step
            ));
        }
        window(&self.window, e).or_else(|| {
            self.checkpoint
                .violation(e)
                .map(|v| format!("checkpoint: {v}"))
        })
    }
}

fn window(w: &WindowWire, e: &Expect) -> Option<String> {
    len_is("window.counts1", w.counts1.len(), e.boxes)
        .or_else(|| len_is("window.counts2", w.counts2.len(), e.boxes))
}
