//! Configuration: validation errors name the field, the value and the limit;
//! presets validate and round-trip; a run that blows up says where and when.

use crate::common;

use chanmix::config::{ConfigError, RunConfig, PRESETS};
use chanmix::error::OutOfRange;
use chanmix::math::Vector;
use chanmix::sim::{SimError, Simulation};
use common::*;

fn preset(name: &str, overrides: &[&str]) -> RunConfig {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    RunConfig::preset(name, &o).expect("parses")
}

/// Validation must fail with an out-of-range error on `field`, whose
/// message names the field, shows `value` and contains `limit`.
fn rejects(c: &RunConfig, field: &str, value: &str, limit: &str) {
    out_of_range(c.validate(false).map(drop), field, value, limit);
}

/// Parsing must fail with an out-of-range error (as `rejects`).
fn rejects_parse(preset: &str, overrides: &[&str], field: &str, value: &str, limit: &str) {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    out_of_range(RunConfig::preset(preset, &o).map(drop), field, value, limit);
}

fn out_of_range(r: Result<(), ConfigError>, field: &str, value: &str, limit: &str) {
    match r {
        Err(ConfigError::OutOfRange(e)) => {
            let OutOfRange {
                field: f,
                value: v,
                limit: l,
            } = &e;
            assert_eq!(f, field, "{e}");
            assert_eq!(v, value, "{e}");
            assert!(l.contains(limit), "limit '{l}' should mention '{limit}'");
            let msg = e.to_string();
            for part in [field, value, limit] {
                assert!(msg.contains(part), "'{msg}' should contain '{part}'");
            }
        }
        other => panic!("{field} = {value}: expected an out-of-range error, got {other:?}"),
    }
}

#[test]
fn radius_must_be_positive_and_finite() {
    rejects(
        &preset("quick-2d", &["material.radius=0"]),
        "material.radius",
        "0",
        "> 0",
    );
    rejects(
        &preset("quick-2d", &["material.radius=-1e-5"]),
        "material.radius",
        "-0.00001",
        "> 0",
    );
    // `nan` and `inf` are TOML float literals, so the override parses as a float.
    let c = preset("quick-2d", &["material.radius=nan"]);
    assert!(c.material.radius.is_nan());
    rejects(&c, "material.radius", "NaN", "finite");
    let c = preset("quick-2d", &["material.radius=inf"]);
    assert_eq!(c.material.radius, f64::INFINITY);
    rejects(&c, "material.radius", "inf", "finite");
    rejects(
        &preset("quick-2d", &["material.radius=-inf"]),
        "material.radius",
        "-inf",
        "finite",
    );
    rejects(
        &preset("quick-2d", &["numerics.dt=nan"]),
        "numerics.dt",
        "NaN",
        "finite",
    );
    rejects(
        &preset("quick-2d", &["domain.lx=inf"]),
        "domain.lx",
        "inf",
        "finite",
    );
    rejects(
        &preset("quick-2d", &["particles.volume_fraction=nan"]),
        "particles.volume_fraction",
        "NaN",
        "finite",
    );
}

#[test]
fn volume_fraction_limits_in_2d_and_3d() {
    for v in ["0", "-0.1", "0.56", "1"] {
        let c = preset("quick-2d", &[&format!("particles.volume_fraction={v}")]);
        let shown = c.particles.volume_fraction.to_string();
        rejects(&c, "particles.volume_fraction", &shown, "(0, 0.55]");
    }
    for v in ["0.001", "0.2", "0.55"] {
        let c = preset("quick-2d", &[&format!("particles.volume_fraction={v}")]);
        c.validate(false)
            .unwrap_or_else(|e| panic!("rho_v = {v}: {e}"));
    }
    for v in ["0", "0.39", "0.55"] {
        let c = preset("paper-3d", &[&format!("particles.volume_fraction={v}")]);
        let shown = c.particles.volume_fraction.to_string();
        rejects(&c, "particles.volume_fraction", &shown, "(0, 0.38]");
    }
    for v in ["0.2", "0.38"] {
        let c = preset("paper-3d", &[&format!("particles.volume_fraction={v}")]);
        c.validate(false)
            .unwrap_or_else(|e| panic!("3D rho_v = {v}: {e}"));
    }
}

#[test]
fn dt_above_a_tenth_of_the_contact_time() {
    let tc = chanmix::params::Material::default().contact_time().unwrap();
    let limit = tc / 10.0;
    // Just above and just below the limit.
    let above = preset("quick-2d", &[&format!("numerics.dt={:e}", limit * 1.01)]);
    let below = preset("quick-2d", &[&format!("numerics.dt={:e}", limit * 0.99)]);
    rejects(
        &above,
        "numerics.dt",
        &chanmix::error::num(above.numerics.dt),
        "t_c/10",
    );
    match above.validate(false) {
        Err(e) => assert!(e.to_string().contains(&format!("{limit:e}")), "{e}"),
        Ok(_) => unreachable!(),
    }
    let w = above.validate(true).expect("--force runs anyway");
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("warning") && w[0].contains("numerics.dt") && w[0].contains("t_c/10"));
    assert_eq!(below.validate(false).unwrap(), Vec::<String>::new());
    // Without contacts there is no t_c to respect.
    let free = preset(
        "quick-2d",
        &[
            &format!("numerics.dt={:e}", limit * 1.01),
            "physics.contacts=false",
        ],
    );
    assert!(free.validate(false).is_ok());
}

#[test]
fn box_must_hold_four_diameters() {
    // r = 1e-5 m: 4 diameters = 8e-5 m.
    rejects(
        &preset("quick-2d", &["domain.ly=7.9e-5"]),
        "domain.ly",
        "0.000079",
        "4 particle diameters",
    );
    rejects(
        &preset("quick-2d", &["domain.lx=7.9e-5"]),
        "domain.lx",
        "0.000079",
        "4 particle diameters",
    );
    rejects(
        &preset("paper-3d", &["domain.lz=7.9e-5"]),
        "domain.lz",
        "0.000079",
        "4 particle diameters",
    );
    rejects(
        &preset("quick-2d", &["domain.ly=0"]),
        "domain.ly",
        "0",
        "> 0",
    );
    // Exactly 4 diameters is allowed.
    assert!(preset(
        "quick-2d",
        &["domain.ly=8e-5", "particles.volume_fraction=0.1"]
    )
    .validate(false)
    .is_ok());
}

#[test]
fn dimension_and_lz() {
    // The dimension is the box's: `dim` and `domain.lz` must agree when the
    // text is read (a RunConfig with one but not the other cannot exist).
    rejects_parse(
        "quick-2d",
        &["domain.lz=0.001"],
        "domain.lz",
        "0.001",
        "only allowed in 3D",
    );
    rejects_parse(
        "quick-2d",
        &["dim=3"],
        "domain.lz",
        "missing",
        "required in 3D",
    );
    rejects_parse("quick-2d", &["dim=4"], "dim", "4", "2 or 3");
    let c = preset("quick-2d", &["dim=3", "domain.lz=0.0003"]);
    assert_eq!(c.dim().n(), 3);
    assert_eq!(c.domain.lengths(), vec![0.002, 0.0005, 0.0003]);
    rejects_parse(
        "paper-3d",
        &["dim=2"],
        "domain.lz",
        "0.0003",
        "only allowed in 3D",
    );
}

#[test]
fn unknown_keys_and_bad_overrides_are_errors() {
    for bad in [
        "physics.colour=1",
        "foo.bar=1",
        "numerics.skinn=0.4",
        "colour=1",
    ] {
        match RunConfig::preset("quick-2d", &[bad.to_string()]) {
            Err(ConfigError::Parse(msg)) => {
                let key = bad.split('=').next().unwrap().rsplit('.').next().unwrap();
                let top = bad.split('.').next().unwrap().split('=').next().unwrap();
                assert!(
                    msg.contains(key) || msg.contains(top),
                    "'{msg}' should name the key of '{bad}'"
                );
            }
            other => panic!("{bad}: expected a parse error, got {other:?}"),
        }
    }
    // Wrong type.
    assert!(matches!(
        RunConfig::preset("quick-2d", &["physics.contacts=3".into()]),
        Err(ConfigError::Parse(_))
    ));
    assert!(matches!(
        RunConfig::preset("quick-2d", &["physics.drag=\"cubic\"".into()]),
        Err(ConfigError::Parse(_))
    ));
    for bad in ["material.radius", "=1", "material..radius=1", "seed.x=1"] {
        assert!(
            matches!(
                RunConfig::preset("quick-2d", &[bad.to_string()]),
                Err(ConfigError::BadOverride(_))
            ),
            "{bad}"
        );
    }
    assert!(matches!(
        RunConfig::preset("quick-3d", &[]),
        Err(ConfigError::UnknownPreset(_))
    ));
}

#[test]
fn presets_validate_and_round_trip() {
    for (name, _) in PRESETS {
        for extra in [
            &[][..],
            &[
                "turbulence.pool_size=100000000",
                "turbulence.tracer_every=1",
                "record.checkpoint_every=\"0.05 transit\"",
                "record.frame_every=\"2 ms\"",
            ][..],
        ] {
            let c = preset(name, extra);
            let w = c
                .validate(false)
                .unwrap_or_else(|e| panic!("preset {name}: {e}"));
            assert!(w.is_empty(), "{name}: {w:?}");
            let text = c.to_toml();
            let back = RunConfig::from_toml_with(&text, &[]).unwrap();
            assert_eq!(back, c, "{name} does not round-trip:\n{text}");
            // Twice: the TOML is a fixed point.
            assert_eq!(back.to_toml(), text);
        }
    }
    // Overrides survive the round trip too.
    let c = preset(
        "quick-2d",
        &[
            "seed=77",
            "physics.drag=\"stokes\"",
            "material.radius=1.1e-5",
        ],
    );
    let back = RunConfig::from_toml_with(&c.to_toml(), &[]).unwrap();
    assert_eq!(back.seed, 77);
    assert_eq!(back, c);
}

// ------------------------------------------------ upper bounds (F10)

/// What the message of any config error must not hold: a number in its
/// plain decimal form of hundreds of digits.
fn compact(e: &ConfigError) {
    let msg = e.to_string();
    let longest = msg
        .split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0);
    assert!(longest <= 20, "a {longest}-digit number in '{msg}'");
}

#[test]
fn skin_is_bounded_by_the_list_and_the_box() {
    // 1e308 made every pair a candidate (N^2 memory, outside the estimate).
    let c = preset("quick-2d", &["numerics.skin=1e308"]);
    rejects(&c, "numerics.skin", "1e308", "at most 10 particle radii");
    compact(&c.validate(false).unwrap_err());
    rejects(
        &preset("quick-2d", &["numerics.skin=10.5"]),
        "numerics.skin",
        "10.5",
        "at most 10 particle radii",
    );
    preset("quick-2d", &["numerics.skin=10"])
        .validate(false)
        .expect("the largest skin is accepted");
    // In a box 10 radii wide, the cutoff (2 + skin) r must stay inside it.
    let narrow = |skin: &str| {
        preset(
            "quick-2d",
            &["domain.ly=1e-4", &format!("numerics.skin={skin}")],
        )
    };
    rejects(
        &narrow("8.5"),
        "numerics.skin",
        "8.5",
        "stays within the shortest box side L_y = 0.0001 m",
    );
    narrow("8")
        .validate(false)
        .expect("a cutoff of the box width");
}

/// Candidate pairs of a filled quick-2d box (contacts only) after one step.
fn candidate_pairs(skin: f64) -> (RunConfig, usize) {
    let c = preset(
        "quick-2d",
        &[
            "physics.inflow=false",
            "turbulence.enabled=false",
            "physics.drag=\"none\"",
            &format!("numerics.skin={skin}"),
        ],
    );
    c.validate(false).expect("valid");
    let mut sim = Simulation::<2>::new(&c).unwrap();
    sim.run(1).unwrap();
    (c, sim.candidate_pairs())
}

#[test]
fn memory_estimate_covers_the_neighbour_list_at_any_accepted_skin() {
    // The bytes per particle were measured at the default skin; whatever a
    // larger one adds to the list (8 bytes a pair entry) must be estimated.
    let (c0, p0) = candidate_pairs(0.4);
    let b0 = c0.cost(1, 1).bytes;
    for skin in [2.0, 5.0, chanmix::config::MAX_SKIN] {
        let (c, p) = candidate_pairs(skin);
        assert!(p > p0, "skin {skin}: {p} pairs, default {p0}");
        let grown = c.cost(1, 1).bytes - b0;
        let needed = 8.0 * (p - p0) as f64;
        assert!(
            grown >= needed,
            "skin {skin}: the estimate grew by {grown} bytes, the list by {needed}"
        );
    }
}

#[test]
fn memory_estimate_covers_the_tracer_pool_and_the_base_grid() {
    let base = preset("quick-2d", &[]);
    let b0 = base.cost(1, 1).bytes;
    // A pool of 1e8 tracers: chi, a and u (2 components each), 8 bytes apiece.
    let pool = preset("quick-2d", &["turbulence.pool_size=100000000"]);
    pool.validate(false).expect("valid");
    let tracers = (1e8 - base.pool_size() as f64) * 5.0 * 8.0;
    let grown = pool.cost(1, 1).bytes - b0;
    assert!(grown >= tracers, "pool: +{grown} bytes for {tracers}");
    // 1e7 boxes of two species' u32 counts.
    let grid = preset("quick-2d", &["record.grid=[10000, 1000]"]);
    grid.validate(false).expect("valid");
    let counts = (1e7 - 40.0 * 20.0) * 2.0 * 4.0;
    let grown = grid.cost(1, 1).bytes - b0;
    assert!(grown >= counts, "grid: +{grown} bytes for {counts}");
}

#[test]
fn indices_are_bounded_before_they_overflow() {
    // More particles than 32-bit indices hold: the box is at fault ...
    let big = preset("quick-2d", &["domain.lx=100", "domain.ly=100"]);
    rejects(
        &big,
        "domain",
        "100 x 100 m",
        "particle and tracer indices are 32-bit",
    );
    // ... or the radius, when the paper's would fit.
    rejects(
        &preset(
            "quick-2d",
            &["material.radius=1e-9", "physics.contacts=false"],
        ),
        "material.radius",
        "0.000000001",
        "particle and tracer indices are 32-bit",
    );
    // A nearly empty but huge box: 1.7e11 cells of the neighbour grid.
    rejects(
        &preset(
            "quick-2d",
            &[
                "domain.lx=10",
                "domain.ly=10",
                "particles.volume_fraction=1e-12",
            ],
        ),
        "domain",
        "10 x 10 m",
        "cell indices are 32-bit",
    );
    rejects(
        &preset("quick-2d", &["turbulence.pool_size=4294967296"]),
        "turbulence.pool_size",
        "4294967296",
        "32-bit index",
    );
}

// ------------------------------------------- the field at fault (F15)

#[test]
fn errors_name_the_input_at_fault_not_a_quantity_derived_from_it() {
    // A zero tracer step made the burn-in "inf tracer steps".
    rejects(
        &preset("quick-2d", &["turbulence.tracer_every=0"]),
        "turbulence.tracer_every",
        "0",
        ">= 1",
    );
    rejects(
        &preset("quick-2d", &["numerics.dt=0"]),
        "numerics.dt",
        "0",
        "> 0",
    );
    // A mass underflowing to 0 made the contact look overdamped.
    let c = preset("quick-2d", &["material.radius=1e-300"]);
    rejects(&c, "material.radius", "1e-300", "particle mass");
    compact(&c.validate(false).unwrap_err());
    rejects(
        &preset("quick-2d", &["material.density=1e-310"]),
        "material.density",
        "1e-310",
        "particle mass",
    );
    // A radius whose mass the paper's damping overdamps is the radius's.
    rejects(
        &preset("quick-2d", &["material.radius=1e-9"]),
        "material.radius",
        "0.000000001",
        "the contact is overdamped",
    );
    // A really overdamped contact is the damping's, with its limit.
    let c = preset("quick-2d", &["material.damping=1e-3"]);
    let m = c.material.mass();
    rejects(
        &c,
        "material.damping",
        "0.001",
        &format!(
            "overdamped: gamma0 must be < sqrt(2 k m) = {:e} kg/s",
            (2.0 * m).sqrt()
        ),
    );
    // R_lambda = 1e-300 is refused for sigma_chi^2, in exponent form.
    let c = preset("quick-2d", &["turbulence.reynolds=1e-300"]);
    rejects(&c, "turbulence.reynolds", "1e-300", ">= 3.41");
    compact(&c.validate(false).unwrap_err());
    // A viscosity whose scales underflow is the viscosity's.
    let c = preset("quick-2d", &["material.viscosity=1e-300"]);
    rejects(&c, "material.viscosity", "1e-300", "positive normal number");
    compact(&c.validate(false).unwrap_err());
}

#[test]
fn derived_quantity_errors_give_advice_that_can_work() {
    // t_c/10 below the smallest dt: no dt helps, the stiffness is at fault.
    let c = preset("quick-2d", &["material.stiffness=1e6"]);
    rejects(
        &c,
        "material.stiffness",
        "1000000",
        "so no step resolves the contact",
    );
    assert_eq!(c.validate(true).expect("--force runs anyway").len(), 1);
    // 0.1 t_eta below the smallest dt: lowering dt cannot help.
    let c = preset("quick-2d", &["turbulence.reynolds=1e5"]);
    rejects(
        &c,
        "turbulence.reynolds",
        "100000",
        "lower turbulence.reynolds",
    );
    let e = c.validate(false).unwrap_err().to_string();
    assert!(!e.contains("lower numerics.dt"), "{e}");
    // A burn-in too long at the largest tracer step: only a shorter burn-in helps.
    let c = preset("quick-2d", &["turbulence.burn_in=1e9"]);
    rejects(
        &c,
        "turbulence.burn_in",
        "1000000000",
        "lower turbulence.burn_in",
    );
    let e = c.validate(false).unwrap_err().to_string();
    assert!(!e.contains("raise"), "{e}");
    // A tracer step too short for the burn-in: the tracer step is at fault,
    // and the tracer_every it names does fit.
    let c = preset(
        "quick-2d",
        &[
            "turbulence.reynolds=50",
            "numerics.dt=1e-9",
            "turbulence.tracer_every=1",
        ],
    );
    let e = match c.validate(false) {
        Err(ConfigError::OutOfRange(e)) => e,
        other => panic!("expected an error, got {other:?}"),
    };
    assert_eq!(e.field, "turbulence.tracer_every", "{e}");
    let need: u64 = e
        .limit
        .split("raise turbulence.tracer_every to at least ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no advice in '{e}'"));
    let fixed = preset(
        "quick-2d",
        &[
            "turbulence.reynolds=50",
            "numerics.dt=1e-9",
            &format!("turbulence.tracer_every={need}"),
        ],
    );
    fixed
        .validate(false)
        .unwrap_or_else(|e| panic!("the advice fails: {e}"));
}

// ------------------------------------------------------------ blow-ups

/// A closed quick-2d box with `n` particles spread along the centre line
/// (far apart: no contacts), without drag (so a fast particle keeps its
/// speed exactly).
fn spread(n: usize) -> (RunConfig, Vec<Vector<2>>, Vec<Vector<2>>) {
    let c = cfg(
        "quick-2d",
        &[
            "physics.inflow=false",
            "turbulence.enabled=false",
            "physics.drag=\"none\"",
        ],
    );
    let (lx, ly) = (c.domain.lx, c.domain.ly);
    let pos = (0..n)
        .map(|k| Vector::<2>::new(lx * (k as f64 + 0.5) / n as f64, 0.5 * ly))
        .collect();
    let vel = vec![Vector::<2>::new(c.derived().mean_velocity, 0.0); n];
    (c, pos, vel)
}

fn blow_up(err: Result<(), SimError>) -> (u64, u64, String) {
    match err {
        Err(SimError::BlowUp { step, id, what }) => (step, id, what),
        other => panic!("expected a blow-up, got {other:?}"),
    }
}

#[test]
fn nan_velocity_is_a_blow_up_naming_the_particle_and_step() {
    let (c, pos, mut vel) = spread(10);
    vel[5][1] = f64::NAN;
    let mut sim = hand_sim(&c, hand_state(42, c.domain.ly, &pos, &vel));
    let (step, id, what) = blow_up(sim.step());
    assert_eq!((step, id), (42, 5), "{what}");
    assert!(what.contains("non-finite"), "{what}");
    let msg = SimError::BlowUp { step, id, what }.to_string();
    assert!(
        msg.contains("step 42") && msg.contains("particle 5"),
        "{msg}"
    );

    // Several bad particles: the lowest id is named, whatever the order.
    let (c, mut pos, mut vel) = spread(10);
    vel[7][0] = f64::INFINITY;
    pos[3][0] = f64::NAN;
    let mut sim = hand_sim(&c, hand_state(42, c.domain.ly, &pos, &vel));
    assert_eq!(blow_up(sim.step()).1, 3);

    // A sound state runs, and goes bad only when it goes bad.
    let (c, pos, vel) = spread(10);
    let mut sim = hand_sim(&c, hand_state(0, c.domain.ly, &pos, &vel));
    sim.run(10).unwrap();
    let mut st = sim.into_state();
    st.particles.vel[8][1] = f64::NAN;
    let mut sim = chanmix::sim::Simulation::from_state(chanmix::sim::Setup::new(&c), st);
    let (step, id, _) = blow_up(sim.step());
    assert_eq!((step, id), (10, 8));
}

#[test]
fn crossing_the_box_in_one_step_is_a_blow_up() {
    let (c, pos, mut vel) = spread(10);
    let (ly, dt) = (c.domain.ly, c.numerics.dt);
    // 0.6 Ly in one step from the centre: a legal reflection at y = Ly.
    vel[4][1] = 0.6 * ly / dt;
    let mut sim = hand_sim(&c, hand_state(7, ly, &pos, &vel));
    sim.step().unwrap();
    let s = sim.state();
    assert!(s.particles.vel[4][1] < 0.0, "reflected");
    assert!((s.particles.pos[4][1] - 0.9 * ly).abs() <= 1e-12 * ly);
    assert_eq!(s.counters.wall_hits, 1);
    // 3 Ly in one step: through the far wall and out.
    for v in [3.0, -3.0, 1.6] {
        let (c, pos, mut vel) = spread(10);
        vel[6][1] = v * ly / dt;
        let mut sim = hand_sim(&c, hand_state(7, ly, &pos, &vel));
        let (step, id, what) = blow_up(sim.step());
        assert_eq!((step, id), (7, 6), "v = {v} Ly/dt: {what}");
        assert!(what.contains("side wall"), "{what}");
    }
}

/// The Foxglove channel is off unless asked for, and off leaves no trace:
/// the canonical TOML, and so every config hash, is what it was before the
/// channel existed (the reference recordings' hashes are checked against
/// their configs on every open; tests/physics/reference.rs re-records one byte for
/// byte). On, it changes the hash and resolves its own cadence.
#[test]
fn foxglove_channel_is_off_by_default_and_off_leaves_the_hash_alone() {
    for (name, _) in PRESETS {
        let c = preset(name, &[]);
        assert!(!c.record.foxglove && c.record.foxglove_every.is_none());
        assert!(
            !c.to_toml().contains("foxglove"),
            "{name}:\n{}",
            c.to_toml()
        );
        let off = preset(name, &["record.foxglove=false"]);
        assert_eq!(off.hash_hex(), c.hash_hex(), "{name}");
        assert_eq!(off.cadences().unwrap().foxglove_every, None);
        // Off, the resolved cadences serialise as before (the metadata's
        // `cadence_steps` of older recordings still compare equal).
        let k = serde_json::to_string(&off.cadences().unwrap()).unwrap();
        assert!(!k.contains("foxglove"), "{k}");
        let on = preset(name, &["record.foxglove=true"]);
        assert_ne!(on.hash_hex(), c.hash_hex(), "{name}");
        let k = on.cadences().unwrap();
        assert_eq!(
            k.foxglove_every,
            Some(k.frame_every),
            "defaults to frame_every"
        );
        let back = RunConfig::from_toml_with(&on.to_toml(), &[]).unwrap();
        assert_eq!(back, on);
    }
    let c = preset(
        "quick-2d",
        &[
            "record.foxglove=true",
            "record.foxglove_every=\"0.01 transit\"",
        ],
    );
    let k = c.cadences().unwrap();
    let want = (0.01 * c.transit_time() / c.numerics.dt).round() as u64;
    assert_eq!(k.foxglove_every, Some(want));
    assert!(!c.record.all_in_steps());
    // A cadence without the channel is a mistake worth naming, not ignoring.
    match preset("quick-2d", &["record.foxglove_every=500"]).cadences() {
        Err(ConfigError::Parse(m)) => {
            for part in ["record.foxglove_every = 500", "record.foxglove = true"] {
                assert!(m.contains(part), "'{m}' should contain '{part}'");
            }
        }
        other => panic!("expected an error, got {other:?}"),
    }
    out_of_range(
        preset(
            "quick-2d",
            &["record.foxglove=true", "record.foxglove_every=0"],
        )
        .cadences()
        .map(drop),
        "record.foxglove_every",
        "0",
        ">= 1",
    );
}

/// The cost estimates price a multistep point by the integrator's measured
/// speed-up (issue 23): 1 for the fixed step; the table's values at its
/// points, in between in log R, and held beyond its ends.
#[test]
fn the_cost_estimates_price_the_multistep_integrator_by_its_measured_speed_up() {
    use chanmix::config::{Dim, MULTISTEP_SPEEDUP};
    for (name, dim) in [("paper-2d", Dim::Two), ("paper-3d", Dim::Three)] {
        assert_eq!(preset(name, &[]).integrator_speedup(), 1.0);
        let ms = |r: f64| {
            preset(
                name,
                &[
                    "numerics.integrator=\"multistep\"",
                    &format!("turbulence.reynolds={r}"),
                ],
            )
            .integrator_speedup()
        };
        let table: Vec<(f64, f64)> = MULTISTEP_SPEEDUP
            .iter()
            .filter(|e| e.0 == dim)
            .map(|e| (e.1, e.2))
            .collect();
        assert!(table.len() >= 2, "{name}: {table:?}");
        for w in table.windows(2) {
            let ((r0, x0), (r1, x1)) = (w[0], w[1]);
            assert!((ms(r0) - x0).abs() < 1e-12 && (ms(r1) - x1).abs() < 1e-12);
            let mid = ms((r0 * r1).sqrt());
            assert!(
                (mid - 0.5 * (x0 + x1)).abs() < 1e-9,
                "{name}: at the geometric mean of R {r0} and {r1}: {mid}"
            );
        }
        let (first, last) = (table[0], table[table.len() - 1]);
        assert_eq!(ms(first.0 / 2.0), first.1);
        assert_eq!(ms(last.0 * 2.0), last.1);
    }
    // Without contacts, its own measured speed-up at every R in 2D.
    let off = |r: f64| {
        preset(
            "paper-2d",
            &[
                "numerics.integrator=\"multistep\"",
                "physics.contacts=false",
                &format!("turbulence.reynolds={r}"),
            ],
        )
        .integrator_speedup()
    };
    let want = chanmix::config::MULTISTEP_SPEEDUP_NO_CONTACTS[0].1;
    assert!(want > 1.0);
    assert_eq!((off(50.0), off(1000.0)), (want, want));
}
