//! Counter-based random streams.
//!
//! Every random number in chanmix is a pure function of
//! `(seed, purpose, entity, step)`, in the manner of HOOMD-blue: a ChaCha8
//! generator is keyed by the run seed, its 64-bit stream id encodes the
//! purpose and the entity (tracer index, particle id, insertion number), and
//! its block counter starts at the step. A restart therefore needs no RNG
//! state, and the order in which threads visit entities cannot change a
//! single draw.
//!
//! Normal deviates come from our own Box–Muller transform on `libm`
//! (not `rand_distr`), so that the same bits are produced on every platform
//! whatever features other crates enable; `tests/physics/rng.rs` pins golden values.

use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// What a stream is used for; part of the stream id so that purposes never
/// share draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Purpose {
    /// Initial stationary state of a tracer.
    TracerInit = 1,
    /// Wiener increments of a tracer's SDE step.
    TracerStep = 2,
    /// Position of an inflow insertion attempt.
    Insert = 3,
    /// Tracer drawn for a newly inserted particle.
    InsertTracer = 4,
    /// Tracer drawn when a particle is reflected at a side wall.
    WallTracer = 5,
    /// Positions of a pre-filled initial state.
    Fill = 6,
    /// Initial velocities of benchmark states.
    BenchVelocity = 7,
}

/// A random stream for one `(seed, purpose, entity, step)`.
pub struct Stream {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

/// splitmix64 (Steele, Lea & Flood 2014): a tiny generator whose outputs
/// are well mixed even for nearby states. It spreads a run seed over the
/// ChaCha key here; tests use it for reproducible inputs. Not for physics:
/// every physical draw comes from a [`Stream`].
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }

    /// An integer in [0, n) (modulo: slightly biased for huge n; for test inputs).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
}

/// The 32-byte ChaCha key for a run seed: four splitmix64 outputs from the
/// seed, so that nearby seeds give unrelated keys.
fn key(seed: u64) -> [u8; 32] {
    let mut k = [0u8; 32];
    let mut g = SplitMix64(seed ^ 0x6368_616e_6d69_7821); // "chanmix!"
    for chunk in k.chunks_mut(8) {
        chunk.copy_from_slice(&g.next_u64().to_le_bytes());
    }
    k
}

impl Stream {
    /// Opens the stream of `purpose` for `entity` at `step`.
    ///
    /// The stream id is `purpose << 56 | entity` (entities below 2^56), and
    /// the generator starts at block `step * 2^8`, leaving 256 blocks
    /// (2048 u64 draws) per step before two steps could overlap.
    pub fn new(seed: u64, purpose: Purpose, entity: u64, step: u64) -> Self {
        debug_assert!(entity < (1 << 56));
        let mut rng = ChaCha8Rng::from_seed(key(seed));
        rng.set_stream(((purpose as u64) << 56) | (entity & ((1 << 56) - 1)));
        rng.set_word_pos((step as u128) << (8 + 4));
        Stream { rng, spare: None }
    }

    /// A raw 64-bit draw.
    pub fn next_u64(&mut self) -> u64 {
        self.rng.next_u64()
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in (0, 1], safe for a logarithm.
    fn uniform_open0(&mut self) -> f64 {
        ((self.rng.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// A uniform integer in [0, n) by Lemire's multiply-shift with rejection
    /// (unbiased).
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0);
        loop {
            let x = self.rng.next_u64();
            let m = (x as u128) * (n as u128);
            let lo = m as u64;
            if lo >= n.wrapping_neg() % n {
                return (m >> 64) as u64;
            }
        }
    }

    /// A standard normal deviate (Box–Muller on `libm`, pairs cached).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = self.uniform_open0();
        let u2 = self.uniform();
        let r = libm::sqrt(-2.0 * libm::log(u1));
        let (s, c) = libm::sincos(2.0 * std::f64::consts::PI * u2);
        self.spare = Some(r * s);
        r * c
    }
}
