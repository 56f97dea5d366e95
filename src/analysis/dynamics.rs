//! The particle dynamics of an analysed range, from the cumulative counters
//! `/diagnostics` records once per `/slices` window: collisions, overlaps,
//! wall hits and outflow per transit.
//!
//! Why next to the mixing measures: two runs of the same model (two
//! integrators, two time steps, a resume) must agree on these as well as on
//! Lambda and D, and a difference in them (more overlap, fewer collisions)
//! says where a difference in the mixing comes from. They are differences
//! of cumulative counters between the range's ends, so they cost nothing
//! to compute and need no re-simulation.

use crate::config::RunConfig;
use crate::record::wire::DiagnosticsMsg;
use serde::{Deserialize, Serialize};

/// Counter rates over the steps (from, until] of one recording.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Dynamics {
    /// The `/diagnostics` steps the differences are taken between.
    pub from_step: u64,
    /// ... and up to.
    pub until_step: u64,
    /// Transits in the range: (until - from) dt / (L_x / <u_s>).
    pub transits: f64,
    /// Particles in the box, averaged over the `/diagnostics` records in
    /// the range.
    pub mean_particles: f64,
    /// Touching pair-steps per particle per transit (each pair counts for
    /// both its particles): the integral of the contact number, exact for
    /// any integrator with the same dt.
    pub contact_steps_per_particle_per_transit: f64,
    /// Collisions per particle per transit, estimated as the contact
    /// pair-steps over t_c / dt steps per binary contact (none without
    /// contacts or a contact time). An estimate: a contact in a cluster
    /// lasts longer or shorter than a binary one.
    pub collisions_per_particle_per_transit: Option<f64>,
    /// Mean overlap over the range's touching pair-steps [m] (none if no
    /// pair touched in the range).
    pub overlap_mean: Option<f64>,
    /// Largest overlap of the run up to `until_step` [m]: the recorded
    /// counter is a running maximum, so this includes the filling transit.
    pub overlap_max: f64,
    /// Side-wall reflections per particle per transit.
    pub wall_hits_per_particle_per_transit: f64,
    /// Particles leaving the box per transit.
    pub outflow_per_transit: f64,
    /// The same over the mean number in the box (1 for a box that is
    /// replaced once per transit).
    pub outflow_per_particle_per_transit: f64,
    /// Insertion attempts that found no room, per transit.
    pub insert_failures_per_transit: f64,
}

/// The rates of (from, until] from the diagnostics records `diags` (in
/// step order), or `None` when the range holds fewer than one record after
/// `from` or none at or before it (a recording without `/diagnostics` in
/// range, or a range shorter than one window).
pub fn dynamics(
    diags: &[DiagnosticsMsg],
    (from, until): (u64, u64),
    cfg: &RunConfig,
) -> Option<Dynamics> {
    let d0 = diags.iter().rev().find(|d| d.step <= from)?;
    let d1 = diags.iter().rev().find(|d| d.step <= until)?;
    if d1.step <= d0.step {
        return None;
    }
    let inside: Vec<f64> = diags
        .iter()
        .filter(|d| d.step > d0.step && d.step <= d1.step)
        .map(|d| d.species.iter().sum::<u64>() as f64)
        .collect();
    let mean_particles = inside.iter().sum::<f64>() / inside.len() as f64;
    let dt = cfg.numerics.dt;
    let transits = (d1.step - d0.step) as f64 * dt / cfg.transit_time();
    let per = |delta: u64| delta as f64 / transits;
    let per_particle = |delta: u64| {
        if mean_particles > 0.0 {
            per(delta) / mean_particles
        } else {
            0.0
        }
    };
    let pair_steps = d1.contact_pair_steps.saturating_sub(d0.contact_pair_steps);
    let contact_steps = per_particle(2 * pair_steps);
    let collisions = if cfg.physics.contacts {
        cfg.material
            .contact_time()
            .filter(|tc| tc.is_finite() && *tc > 0.0)
            .map(|tc| contact_steps / (tc / dt))
    } else {
        None
    };
    // The recorded mean is over all pair-steps so far: the range's is the
    // difference of the two sums.
    let overlap_mean = (pair_steps > 0).then(|| {
        let s1 = d1.overlap_mean * d1.contact_pair_steps as f64;
        let s0 = d0.overlap_mean * d0.contact_pair_steps as f64;
        (s1 - s0) / pair_steps as f64
    });
    let removed = d1.removed.saturating_sub(d0.removed);
    Some(Dynamics {
        from_step: d0.step,
        until_step: d1.step,
        transits,
        mean_particles,
        contact_steps_per_particle_per_transit: contact_steps,
        collisions_per_particle_per_transit: collisions,
        overlap_mean,
        overlap_max: d1.overlap_max,
        wall_hits_per_particle_per_transit: per_particle(d1.wall_hits.saturating_sub(d0.wall_hits)),
        outflow_per_transit: per(removed),
        outflow_per_particle_per_transit: per_particle(removed),
        insert_failures_per_transit: per(d1.insert_failures.saturating_sub(d0.insert_failures)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diag(step: u64, n: u64, pairs: u64, mean: f64, walls: u64, removed: u64) -> DiagnosticsMsg {
        DiagnosticsMsg {
            step,
            time: 0.0,
            species: vec![n / 2, n - n / 2],
            inserted: 0,
            removed,
            wall_hits: walls,
            insert_failures: 0,
            contacts: 0,
            contact_pair_steps: pairs,
            overlap_max: 1e-9,
            overlap_mean: mean,
            kinetic_energy: 0.0,
            state_hash: String::new(),
        }
    }

    #[test]
    fn the_rates_are_the_counters_differences_over_the_range() {
        let cfg = RunConfig::preset("quick-2d", &[]).unwrap();
        let ts = cfg.transit_time() / cfg.numerics.dt;
        // A transit's worth of steps between the ends, exactly.
        let s1 = 1000;
        let s2 = s1 + ts.round() as u64;
        let d = vec![
            diag(0, 0, 0, 0.0, 0, 0),
            diag(s1, 100, 1000, 2e-9, 10, 50),
            diag((s1 + s2) / 2, 100, 3000, 2.5e-9, 20, 80),
            diag(s2, 300, 5000, 3e-9, 60, 250),
        ];
        let r = dynamics(&d, (s1, s2), &cfg).unwrap();
        assert_eq!((r.from_step, r.until_step), (s1, s2));
        let tr = (s2 - s1) as f64 * cfg.numerics.dt / cfg.transit_time();
        assert!((r.transits - tr).abs() < 1e-12 && (tr - 1.0).abs() < 1e-3);
        assert_eq!(r.mean_particles, 200.0);
        assert!(
            (r.contact_steps_per_particle_per_transit - 2.0 * 4000.0 / tr / 200.0).abs() < 1e-9
        );
        // (5000 * 3e-9 - 1000 * 2e-9) / 4000: the range's pairs only.
        assert!((r.overlap_mean.unwrap() - 13e-6 / 4000.0).abs() < 1e-18);
        assert!((r.wall_hits_per_particle_per_transit - 50.0 / tr / 200.0).abs() < 1e-12);
        assert!((r.outflow_per_transit - 200.0 / tr).abs() < 1e-9);
        let tc = cfg.material.contact_time().unwrap();
        let c = r.collisions_per_particle_per_transit.unwrap();
        assert!((c - r.contact_steps_per_particle_per_transit * cfg.numerics.dt / tc).abs() < 1e-9);
        // Ranges the records cannot bound give nothing.
        assert!(dynamics(&d, (s2, s2 + 10), &cfg).is_none());
        assert!(dynamics(&d[1..], (10, s2), &cfg).is_none());
        // Without contacts, no collision estimate.
        let mut off = cfg.clone();
        off.physics.contacts = false;
        assert!(dynamics(&d, (s1, s2), &off)
            .unwrap()
            .collisions_per_particle_per_transit
            .is_none());
    }
}
