//! `chanmix info`: what a recording holds.

use crate::record::wire::Topic;
use crate::record::{recording_config, scan, Scan};
use anyhow::Result;
use clap::Args;
use std::path::{Path, PathBuf};

/// Options of `chanmix info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The recording (complete or .partial).
    pub file: PathBuf,
    /// Output format.
    #[arg(long, default_value = "text", value_parser = ["text", "json"])]
    pub format: String,
}

/// Runs `chanmix info`.
pub fn run(a: InfoArgs) -> Result<()> {
    let s = scan(&a.file)?;
    let dt: f64 = s
        .meta
        .get("dt")
        .and_then(|d| d.parse().ok())
        .unwrap_or(f64::NAN);
    if a.format == "json" {
        return print_json(&a.file, &s, dt);
    }
    print_identity(&a.file, &s);
    print_config(&s);
    print_eras(&s);
    print_contents(&s, dt);
    println!("viewers");
    for (channel, how) in viewers(&a.file, &s) {
        println!("  {channel:<20} {how}");
    }
    Ok(())
}

/// The channels a viewer can show and how, one line each: what a
/// physicist arriving with a recording wants to know first.
fn viewers(file: &Path, s: &Scan) -> Vec<(String, String)> {
    let f = file.display();
    let n = |t: &str| s.counts.get(t).copied().unwrap_or(0);
    let mut v = Vec::new();
    if n(Topic::Foxglove.name()) > 0 {
        v.push((
            Topic::Foxglove.name().to_string(),
            format!(
                "Foxglove: open {f} (3D panel, display frame {}; colour points by species or speed)",
                crate::record::foxglove::FRAME_ID
            ),
        ));
    }
    if n(Topic::Particles.name()) > 0 {
        v.push((
            Topic::Particles.name().to_string(),
            format!("OVITO/ASE: chanmix export {f} --format xyz -o DIR; ParaView: --format vtu -o DIR (open DIR/*.pvd); Foxglove: --format foxglove -o view.mcap"),
        ));
    } else if !s.checkpoints.is_empty() {
        v.push((
            Topic::Particles.name().to_string(),
            format!("no frames recorded: chanmix export {f} --format xyz|vtu|foxglove -o OUT --resimulate --every K"),
        ));
    }
    if n(Topic::Slices.name()) > 0 {
        v.push((
            format!("{} {}", Topic::Slices.name(), Topic::Diagnostics.name()),
            format!("figures (Lambda(x), D(x), snapshot): chanmix plot {f} --out DIR; numbers: chanmix analyze {f}"),
        ));
    }
    v
}

/// The scan as JSON, with dt and the time covered.
fn print_json(file: &Path, s: &Scan, dt: f64) -> Result<()> {
    let mut v = serde_json::to_value(s)?;
    v["dt"] = serde_json::json!(dt);
    v["viewers"] = viewers(file, s)
        .into_iter()
        .map(|(channel, how)| serde_json::json!({"channel": channel, "how": how}))
        .collect();
    if let Ok(id) = s.identity() {
        v["earlier_configs"] = id
            .eras
            .iter()
            .map(|e| {
                serde_json::json!({
                    "until_step": e.until_step,
                    "config_hash": e.config_hash,
                    "config_toml": e.config.as_ref().map(|(t, _)| t),
                })
            })
            .collect();
    }
    if let Some(l) = s.last_step {
        v["time_covered"] =
            serde_json::json!([s.first_step.unwrap_or(0) as f64 * dt, l as f64 * dt]);
    }
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}

/// File, completeness, damage, stop point and metadata.
fn print_identity(file: &Path, s: &Scan) {
    println!("file            {}", file.display());
    println!("size            {} bytes", s.len);
    println!(
        "complete        {}",
        if s.complete {
            "yes".to_string()
        } else {
            format!("no (readable up to byte {})", s.good_until)
        }
    );
    if let Some(e) = &s.error {
        println!("problem         {e}");
    }
    if let Some(sp) = &s.stopped {
        println!(
            "stopped         at step {} ({}); continue it with `chanmix resume {}`",
            sp.step,
            sp.reason,
            file.display()
        );
    }
    for k in [
        "tool_version",
        "format_version",
        "state_version",
        "seed",
        "dim",
        "dt",
        "config_hash",
        "target_steps",
    ] {
        if let Some(v) = s.meta.get(k) {
            println!("{:<16}{}", k, v);
        }
    }
}

/// The configuration and the cadences in steps.
fn print_config(s: &Scan) {
    if let Ok(cfg) = recording_config(&s.config_toml) {
        let d = cfg.derived();
        let lz = cfg
            .domain
            .lz()
            .map(|z| format!(" x {z}"))
            .unwrap_or_default();
        println!(
            "config          {}D box {} x {}{} m, R_lambda = {}, rho_v = {}, initial = {:?}",
            cfg.dim(),
            cfg.domain.lx,
            cfg.domain.ly,
            lz,
            d.reynolds,
            cfg.particles.volume_fraction,
            cfg.particles.initial
        );
        println!(
            "integrator      {}",
            match cfg.numerics.integrator {
                crate::config::Integrator::Fixed => format!("fixed (dt = {:e} s for every particle)", cfg.numerics.dt),
                crate::config::Integrator::Multistep => format!(
                    "multistep (dt = {:e} s near contacts, walls and the outlet; free flight in closed form for up to {} steps)",
                    cfg.numerics.dt,
                    cfg.coarse_steps()
                ),
            }
        );
        if let Ok(c) = cfg.cadences() {
            println!(
                "cadence         frames/{} tracers/{} slices+diagnostics/{} (sampled /{}) checkpoints/{} steps, grid {:?}",
                c.frame_every,
                c.tracer_frame_every,
                c.slice_window,
                c.sample_every,
                c.checkpoint_every,
                cfg.record.grid
            );
            if let Some(f) = c.foxglove_every {
                println!("                foxglove/{f} steps");
            }
            if !cfg.record.all_in_steps() {
                let r = &cfg.record;
                println!(
                    "                (as configured: frames {}, tracers {}, slices {}, samples {}, checkpoints {})",
                    r.frame_every, r.tracer_frame_every, r.slice_window, r.sample_every, r.checkpoint_every
                );
            }
        }
    }
}

/// The earlier configurations of a recording resumed with `--force` and a
/// changed configuration: which steps each made, and how it differs from
/// the next (what a reader of the run's numbers must know).
fn print_eras(s: &Scan) {
    let Ok(id) = s.identity() else { return };
    let mut first = 0;
    for (k, e) in id.eras.iter().enumerate() {
        let next = id.eras.get(k + 1).map_or(Some(&id.cfg), |n| {
            n.config.as_ref().map(|(_, c)| c.as_ref())
        });
        let how = match (&e.config, next) {
            (Some((_, c)), Some(n)) => c
                .diff(n)
                .iter()
                .map(|d| d.replacen(": recorded ", ": ", 1).replacen(", now ", " -> ", 1))
                .collect::<Vec<_>>()
                .join("; "),
            (None, _) => "the config is not in the recording (forced by an older chanmix): these steps cannot be re-simulated".into(),
            (Some(_), None) => "changed (the next config is not in the recording)".into(),
        };
        println!(
            "{:<16}steps {first}..{}: config {}, then resumed with --force: {how}",
            if k == 0 { "earlier config" } else { "" },
            e.until_step,
            e.config_hash
        );
        first = e.until_step + 1;
    }
}

/// Steps, channels and checkpoints.
fn print_contents(s: &Scan, dt: f64) {
    if let (Some(f), Some(l)) = (s.first_step, s.last_step) {
        println!(
            "steps           {} .. {} ({:.6e} s .. {:.6e} s)",
            f,
            l,
            f as f64 * dt,
            l as f64 * dt
        );
    }
    println!("channels");
    for t in Topic::ALL {
        let n = s.counts.get(t.name()).copied().unwrap_or(0);
        if matches!(t, Topic::Stop | Topic::Foxglove) && n == 0 {
            continue;
        }
        println!(
            "  {:<20} {:>8} messages {:>12} bytes",
            t.name(),
            n,
            s.bytes.get(t.name()).copied().unwrap_or(0)
        );
    }
    let ck = &s.checkpoints;
    let list = if ck.len() <= 12 {
        format!("{ck:?}")
    } else {
        format!("[{}, {}, ..., {}]", ck[0], ck[1], ck[ck.len() - 1])
    };
    println!("checkpoints     {} at steps {}", ck.len(), list);
}
