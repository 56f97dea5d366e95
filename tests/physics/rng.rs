//! Counter-based random streams: golden values, stream separation and the
//! statistics of the transforms. Statistical tolerances are `Z` standard
//! errors of the estimate (derived from the sample size), chi-square critical
//! values the Wilson-Hilferty quantile at the same `Z`.

use chanmix::rng::*;

/// Tolerance in standard errors (two-sided p ~ 6e-7 per check).
const Z: f64 = 5.0;

fn golden_stream() -> Stream {
    Stream::new(42, Purpose::TracerStep, 7, 3)
}

/// Golden values of Stream::new(seed 42, TracerStep, entity 7, step 3), each
/// sequence from a fresh stream. They were computed once from the
/// implementation and pasted here: a change of rand_chacha (its ChaCha8
/// keystream, set_stream or set_word_pos semantics), of our seed-to-key
/// spreading, of the stream-id/step layout, or of our uniform and
/// Box-Muller transforms changes them, and with them every run's results.
/// Such a change must be deliberate (and announced as breaking replay).
#[test]
fn golden_values() {
    let mut s = golden_stream();
    let u64s: Vec<u64> = (0..4).map(|_| s.next_u64()).collect();
    assert_eq!(
        u64s,
        [
            0xd073859931b5a53e,
            0x8422e9465f4ac8ba,
            0x4ec75b31d412f049,
            0x2b2d32054bb3579e
        ]
    );
    let mut s = golden_stream();
    let uni: Vec<f64> = (0..4).map(|_| s.uniform()).collect();
    assert_eq!(
        uni,
        [
            0.8142627238282416,
            0.5161577030951704,
            0.30772943464769376,
            0.16865837697305364
        ]
    );
    // uniform() is the top 53 bits of next_u64().
    for (u, x) in uni.iter().zip(&u64s) {
        assert_eq!(*u, (x >> 11) as f64 / (1u64 << 53) as f64);
    }
    let mut s = golden_stream();
    let nor: Vec<f64> = (0..4).map(|_| s.normal()).collect();
    assert_eq!(
        nor,
        [
            -0.6377487544461544,
            -0.06496878650126976,
            0.7509388912638486,
            1.339089042453487
        ]
    );
    // Box-Muller by hand from the first two draws: (r cos, r sin) of one pair.
    let u1 = ((u64s[0] >> 11) + 1) as f64 / (1u64 << 53) as f64;
    let r = (-2.0 * u1.ln()).sqrt();
    let th = 2.0 * std::f64::consts::PI * uni[1];
    assert!((nor[0] - r * th.cos()).abs() < 1e-14 && (nor[1] - r * th.sin()).abs() < 1e-14);
}

fn first(seed: u64, p: Purpose, entity: u64, step: u64) -> [u64; 4] {
    let mut s = Stream::new(seed, p, entity, step);
    [s.next_u64(), s.next_u64(), s.next_u64(), s.next_u64()]
}

#[test]
fn streams_are_reproducible_and_distinct() {
    let base = first(42, Purpose::TracerStep, 7, 3);
    assert_eq!(
        base,
        first(42, Purpose::TracerStep, 7, 3),
        "same key, same draws"
    );
    let purposes = [
        Purpose::TracerInit,
        Purpose::TracerStep,
        Purpose::Insert,
        Purpose::InsertTracer,
        Purpose::WallTracer,
        Purpose::Fill,
        Purpose::BenchVelocity,
    ];
    let mut all = Vec::new();
    for &p in &purposes {
        for entity in [0, 1, 7, 8, (1 << 56) - 1] {
            for step in [0, 1, 3, 4, 1 << 40] {
                for seed in [0, 1, 42, 43] {
                    all.push(((p as u8, entity, step, seed), first(seed, p, entity, step)));
                }
            }
        }
    }
    // Every (seed, purpose, entity, step) gives its own stream: no first draw
    // is shared by two keys (4 x 700 64-bit values: a chance collision has
    // probability ~1e-13).
    let mut seen = std::collections::HashMap::new();
    for (key, draws) in &all {
        for d in draws {
            if let Some(other) = seen.insert(*d, *key) {
                panic!("streams {key:?} and {other:?} share the draw {d:#x}");
            }
        }
    }
    // One step's stream holds 2048 u64 draws before running into the next
    // step's block range (step << 8 blocks of 16 words): none of step 4's first
    // draws appears among step 3's first 2048, and draw 2048 is step 4's first.
    let next = first(42, Purpose::TracerStep, 7, 4);
    let mut s = Stream::new(42, Purpose::TracerStep, 7, 3);
    let budget: Vec<u64> = (0..2048).map(|_| s.next_u64()).collect();
    assert!(next.iter().all(|d| !budget.contains(d)));
    assert_eq!(s.next_u64(), next[0]);
}

#[test]
fn normal_moments() {
    // 200k streams (entities) x 10 draws, as the tracers use them.
    const STREAMS: u64 = 200_000;
    const PER: usize = 10;
    let n = (STREAMS as usize * PER) as f64;
    let (mut s1, mut s2, mut s3, mut s4, mut pair) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut bins = vec![0u64; 100];
    for e in 0..STREAMS {
        let mut s = Stream::new(7, Purpose::TracerStep, e, 11);
        let mut prev = 0.0;
        for i in 0..PER {
            let z = s.normal();
            assert!(z.is_finite());
            s1 += z;
            s2 += z * z;
            s3 += z * z * z;
            s4 += z * z * z * z;
            if i % 2 == 1 {
                pair += prev * z; // the two members of one Box-Muller pair
            }
            prev = z;
            // Phi(z) = erfc(-z/sqrt 2)/2 should be uniform.
            let u = 0.5 * libm::erfc(-z / std::f64::consts::SQRT_2);
            bins[((u * 100.0) as usize).min(99)] += 1;
        }
    }
    let (m1, m2, m3, m4) = (s1 / n, s2 / n, s3 / n, s4 / n);
    // Standard errors for N(0,1) samples: mean 1/sqrt n; second moment
    // sqrt(2/n); skewness sqrt(6/n); flatness m4/m2^2 sqrt(24/n) (delta method);
    // pair product sqrt(1/(n/2)).
    let checks = [
        ("mean", m1, 0.0, (1.0 / n).sqrt()),
        ("variance", m2, 1.0, (2.0 / n).sqrt()),
        ("skewness", m3, 0.0, (6.0 / n).sqrt()),
        ("flatness", m4 / (m2 * m2), 3.0, (24.0 / n).sqrt()),
        ("pair correlation", pair / (n / 2.0), 0.0, (2.0 / n).sqrt()),
    ];
    for (name, got, want, se) in checks {
        let z = (got - want) / se;
        println!("normal {name}: {got:.6} (expected {want}, se {se:.1e}, z {z:+.2})");
        assert!(z.abs() <= Z, "normal {name}: {got} vs {want}, {z:.2} se");
    }
    let (chi2, crit) = chi_square(&bins);
    println!("normal CDF in 100 bins: chi2 {chi2:.1} (critical {crit:.1})");
    assert!(chi2 <= crit, "normal CDF not uniform: chi2 {chi2} > {crit}");
}

/// Pearson chi-square of equiprobable bins, and its critical value at Z sigma
/// by the Wilson-Hilferty cube-root normal approximation (k - 1 dof).
fn chi_square(bins: &[u64]) -> (f64, f64) {
    let total: u64 = bins.iter().sum();
    let e = total as f64 / bins.len() as f64;
    let chi2 = bins
        .iter()
        .map(|&o| (o as f64 - e).powi(2) / e)
        .sum::<f64>();
    let k = (bins.len() - 1) as f64;
    let c = 2.0 / (9.0 * k);
    (chi2, k * (1.0 - c + Z * c.sqrt()).powi(3))
}

#[test]
fn uniform_and_range() {
    let n = 1_000_000usize;
    let mut s = Stream::new(3, Purpose::Insert, 5, 0);
    let mut sum = 0.0;
    let mut bins = vec![0u64; 64];
    for _ in 0..n {
        let u = s.uniform();
        assert!((0.0..1.0).contains(&u));
        sum += u;
        bins[(u * 64.0) as usize] += 1;
    }
    // Mean of U(0,1): se sqrt(1/12 / n).
    let mean = sum / n as f64;
    let se = (1.0 / (12.0 * n as f64)).sqrt();
    assert!((mean - 0.5).abs() <= Z * se, "uniform mean {mean}");
    let (chi2, crit) = chi_square(&bins);
    println!("uniform: mean {mean:.6} (se {se:.1e}), chi2 {chi2:.1} (critical {crit:.1})");
    assert!(chi2 <= crit, "uniform() not uniform: chi2 {chi2} > {crit}");
    for _ in 0..10_000 {
        let x = s.range(-2.0, 3.0);
        assert!((-2.0..3.0).contains(&x));
    }
}

#[test]
fn below_in_range_and_uniform() {
    let mut s = Stream::new(9, Purpose::WallTracer, 1, 2);
    for n in [1u64, 2, 3, 7, 10, 1000, (1 << 32) + 1, 3 << 62, u64::MAX] {
        for _ in 0..10_000 {
            assert!(s.below(n) < n, "below({n}) out of range");
        }
    }
    assert_eq!(s.below(1), 0);
    // Small n: every value as a bin.
    for n in [3u64, 10, 1000] {
        let draws = 200 * n as usize + 100_000;
        let mut bins = vec![0u64; n as usize];
        for _ in 0..draws {
            bins[s.below(n) as usize] += 1;
        }
        let (chi2, crit) = chi_square(&bins);
        println!(
            "below({n}): chi2 {chi2:.1} with {} dof (critical {crit:.1})",
            n - 1
        );
        assert!(chi2 <= crit, "below({n}) not uniform: chi2 {chi2} > {crit}");
    }
    // n = 3 * 2^62, the worst case for bias: a plain x % n would put [0, 2^62)
    // at twice the probability of the rest (seen in thirds of the range), and
    // multiply-shift without its rejection step would give the values = 0
    // mod 3 twice the probability of the others (seen in residues mod 3).
    let n = 3u64 << 62;
    let (mut thirds, mut residues) = (vec![0u64; 3], vec![0u64; 3]);
    for _ in 0..300_000 {
        let x = s.below(n);
        thirds[(x >> 62) as usize] += 1;
        residues[(x % 3) as usize] += 1;
    }
    for (what, bins) in [("thirds", &thirds), ("residues mod 3", &residues)] {
        let (chi2, crit) = chi_square(bins);
        println!("below(3 * 2^62) in {what}: {bins:?}, chi2 {chi2:.2} (critical {crit:.1})");
        assert!(chi2 <= crit, "below(3 * 2^62) biased in {what}: {bins:?}");
    }
}

#[test]
#[should_panic(expected = "n > 0")]
fn below_zero_panics() {
    Stream::new(1, Purpose::Fill, 0, 0).below(0);
}
