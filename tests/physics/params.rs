//! Parameters derived from R_lambda (physics-notes §1) against hand
//! formulas and the paper's Table I, and the `chanmix params` command.

use chanmix::cli::{Cli, Command};
use chanmix::params::{paper_differences, paper_table_i, Derived, Material};
use clap::Parser;

/// Relative agreement of two computations of one formula in a different
/// order of operations: a few tens of roundings.
const REL: f64 = 1e-13;

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs()
}

#[test]
fn derived_at_r300_matches_hand_formulas() {
    let m = Material::default();
    let d = Derived::new(300.0, &m);
    let r: f64 = 300.0;
    let nu = 1.64e-5;
    let dh = 2.0 * 0.2 * 0.358 / (0.2 + 0.358);
    assert!(close(dh, 0.25663, 2e-5), "D_H = {dh}");
    let us = r * r * nu / (15.0 * dh);
    let su = us; // L = D_H in both definitions: 100 % intensity
    let eps = su.powi(3) / dh;
    let tau_eta = (nu / eps).sqrt();
    let radius = 1.0e-5;
    let tau_i = 4.0 * radius * radius * 3000.0 / (18.0 * nu * 1.140);
    let st = tau_i / tau_eta;
    let (c0, a0) = (7.0, 3.3);
    let tl = 2.0 * su * su / (c0 * eps);
    let te = c0 * nu.sqrt() / (2.0 * a0 * eps.sqrt());
    let de = 2.0 * nu * r * r / (15.0 * c0);
    let chi2 = -0.354 + 0.289 * r.ln();
    for (name, ours, want) in [
        ("u_s", d.mean_velocity, us),
        ("sigma_u2", d.sigma_u2, su * su),
        ("eps", d.mean_dissipation, eps),
        ("tau_eta", d.tau_eta, tau_eta),
        ("St", d.stokes, st),
        ("T_L", d.t_lagrangian, tl),
        ("t_eta", d.t_eta, te),
        ("T_chi", d.t_chi, tl),
        ("D_E", d.taylor_diffusivity, de),
        ("D_E = sigma_u^2 T_L", d.taylor_diffusivity, su * su * tl),
        ("sigma_chi2", d.sigma_chi2, chi2),
    ] {
        assert!(close(ours, want, REL), "{name}: {ours:e} vs {want:e}");
    }
    // The printed R = 300 row and the notes' numbers.
    assert!(close(d.mean_velocity, 0.3834, 0.5e-4 / 0.3834));
    assert!(close(d.mean_dissipation, 0.2197, 0.5e-4 / 0.2197));
    assert!(close(d.sigma_u2, 0.1470, 0.5e-4 / 0.1470));
    assert!(close(d.stokes, 0.4127, 0.5e-4 / 0.4127));
    // T_L / t_tr = 2.93 at every R for the paper-2d box (physics-notes §6).
    let t_tr = 0.025 / d.mean_velocity;
    assert!(close(d.t_lagrangian / t_tr, 2.93, 0.005 / 2.93));
    // Stokes time of the material.
    assert!(close(m.stokes_time(), tau_i, REL));
}

#[test]
fn paper_table_differs_only_in_its_misprints() {
    let m = Material::default();
    let mut misprints = Vec::new();
    for row in paper_table_i() {
        let d = Derived::new(row.0, &m);
        for (col, printed) in paper_differences(&d) {
            match col.as_str() {
                // The St column is internally inconsistent in its last digits
                // (St(1000)/St(900) printed 1.37184 vs (10/9)^3 = 1.37174, and
                // St ~ R^3 exactly), so no single rho_f reproduces every
                // printed digit: a flagged St must still agree to 2e-4.
                "St" => {
                    assert_eq!(printed, row.1);
                    let rel = (d.stokes - printed).abs() / printed;
                    assert!(
                        rel < 2e-4,
                        "R = {}: St {} vs printed {printed}",
                        row.0,
                        d.stokes
                    );
                }
                _ => misprints.push((row.0, col, printed)),
            }
        }
    }
    assert_eq!(
        misprints,
        vec![
            (400.0, "u_s".to_string(), 6.817),
            (900.0, "sigma_u2".to_string(), 1.191),
        ]
    );
    // And the values behind the misprints are the printed digits shifted
    // by a decade.
    assert!(close(
        Derived::new(400.0, &m).mean_velocity,
        0.6817,
        0.6e-4 / 0.6817
    ));
    assert!(close(
        Derived::new(900.0, &m).sigma_u2,
        11.91,
        0.6e-2 / 11.91
    ));
    // The inconsistency itself: St ~ R^3 from the formulas, not in print.
    let st = |r: f64| Derived::new(r, &m).stokes;
    assert!(close(st(1000.0) / st(900.0), (10.0f64 / 9.0).powi(3), REL));
    assert!((15.2840 / 11.1412 - (10.0f64 / 9.0).powi(3)).abs() > 5e-5);
    // Not a Table I row: nothing to compare.
    assert!(paper_differences(&Derived::new(350.0, &m)).is_empty());
}

#[test]
fn params_command_line_parses() {
    for fmt in ["csv", "json", "table"] {
        let cli = Cli::try_parse_from([
            "chanmix",
            "params",
            "--reynolds",
            "50,300,1000",
            "--format",
            fmt,
        ])
        .unwrap();
        match cli.command {
            Command::Params(a) => {
                assert_eq!(a.format, fmt);
                assert_eq!(a.reynolds, vec![50.0, 300.0, 1000.0]);
                assert_eq!(a.dim, 2);
                assert_eq!(a.rho_v, 0.2);
            }
            other => panic!("parsed as {other:?}"),
        }
    }
    assert!(Cli::try_parse_from(["chanmix", "params", "--format", "xml"]).is_err());
    assert!(Cli::try_parse_from(["chanmix", "params", "--reynolds", "abc"]).is_err());
}

#[test]
fn params_binary_prints_json_and_csv() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_chanmix"))
        .args(["params", "--reynolds", "50,300,1000", "--format", "json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    let m = Material::default();
    for (row, r) in rows.iter().zip([50.0, 300.0, 1000.0]) {
        let d = Derived::new(r, &m);
        assert_eq!(row["reynolds"].as_f64(), Some(r));
        // JSON prints f64 exactly (shortest round trip).
        assert_eq!(row["mean_velocity"].as_f64(), Some(d.mean_velocity));
        assert_eq!(row["stokes"].as_f64(), Some(d.stokes));
        assert_eq!(
            row["taylor_diffusivity"].as_f64(),
            Some(d.taylor_diffusivity)
        );
        let tt = row["transit_time"].as_f64().unwrap();
        assert!(close(tt, 0.025 / d.mean_velocity, REL));
        assert!(row["paper_differs"].is_array());
    }
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_chanmix"))
        .args(["params", "--reynolds", "50,300,1000", "--format", "csv"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4, "{text}");
    let header: Vec<&str> = lines[0].split(',').collect();
    assert_eq!(header[0], "R_lambda");
    for l in &lines[1..] {
        assert_eq!(l.split(',').count(), header.len(), "{l}");
    }
    let u: f64 = lines[2].split(',').nth(2).unwrap().parse().unwrap();
    assert_eq!(u, Derived::new(300.0, &m).mean_velocity);
    // A bad R is refused with a message naming it.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_chanmix"))
        .args(["params", "--reynolds", "2"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--reynolds = 2"));
}
