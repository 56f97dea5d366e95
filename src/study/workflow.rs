//! row's `workflow.toml` for a workspace (row 1.x, glotzerlab): action
//! `record` (product `run.mcap`) and action `analyze` (product
//! `analysis.json`, after `record`), both running `chanmix study
//! run-point`, with resources and walltimes from the cost estimate.
//!
//! row selects the directories of an action element by conditions on the
//! state point, so the points are put into walltime classes and each class
//! is one `[[action]]` element named `record` whose `group.include` lists
//! the state-point values (all but the seed) of its points: short points
//! share a job (up to `jobs.group_minutes` of work), long ones run alone,
//! each asking for its estimate times `jobs.walltime_factor` plus five
//! minutes, at most `jobs.max_walltime_hours`. A point longer than that
//! stops gracefully before the walltime runs out (row passes it as
//! `ACTION_WALLTIME_IN_MINUTES`) and the next `row submit` resumes it.
//!
//! The command starts with `trap '' TERM`: row's batch script forwards no
//! signal, and a batch shell killed by the SIGTERM of a preemption or a
//! `scancel --signal=TERM --full` would leave chanmix orphaned. Ignoring it
//! in the shell (chanmix installs its own handler, so it still stops
//! gracefully on it) lets the shell wait for the stop and then run row's
//! exit trap.

use super::cost::{point_cost, Rate};
use super::statepoint::Value;
use super::workspace::{write_file, PointDir, Workspace};
use crate::error::StudyError;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The walltime classes of long points [minutes].
const LADDER: [f64; 9] = [
    30.0, 60.0, 120.0, 240.0, 480.0, 720.0, 1440.0, 2880.0, 4320.0,
];
/// Minutes added to every walltime (start-up, the analysis, the stop margin).
const SLACK_MINUTES: f64 = 5.0;
/// Walltime asked for per point of the `analyze` action [minutes].
const ANALYZE_MINUTES: u64 = 2;
/// Points per `analyze` job.
const ANALYZE_GROUP: usize = 50;

/// `HH:MM:SS`, or row's `D days, HH:MM:SS` from a day on.
fn walltime(minutes: f64) -> String {
    let m = minutes.ceil().max(1.0) as u64;
    let (d, h, mm) = (m / 1440, m / 60 % 24, m % 60);
    if d > 0 {
        format!("{d} days, {h:02}:{mm:02}:00")
    } else {
        format!("{h:02}:{mm:02}:00")
    }
}

/// A state-point value as a TOML literal of the same JSON type.
fn literal(v: &Value) -> String {
    v.to_toml().to_string()
}

/// One `[[action.group.include]]` entry selecting the points whose values
/// (all keys but the seed) are these.
fn include(values: &[(String, Value)]) -> String {
    let conds: Vec<String> = values
        .iter()
        .map(|(k, v)| format!("[\"/{}\", \"==\", {}]", k.replace('.', "/"), literal(v)))
        .collect();
    format!("[[action.group.include]]\nall = [{}]\n", conds.join(", "))
}

/// The command of the actions.
fn command(exe: &str, extra: &str) -> String {
    format!(
        "trap '' TERM; {exe} study run-point{extra} --threads \"$ACTION_THREADS_PER_PROCESS\" --in {{workspace_path}} {{directories}}"
    )
}

/// Writes `workflow.toml` into the workspace root for `points`.
pub fn write(ws: &Workspace, points: &[&PointDir], rate: &Rate) -> Result<(), StudyError> {
    let text = render(ws, points, rate, &chanmix_command());
    write_file(&ws.root.join("workflow.toml"), &text)
}

/// How the workflow calls chanmix: `$CHANMIX_COMMAND`, else this
/// executable's absolute path (so that a job finds the binary that made
/// the workspace, whatever its PATH).
pub fn chanmix_command() -> String {
    if let Ok(c) = std::env::var("CHANMIX_COMMAND") {
        return c;
    }
    std::env::current_exe()
        .ok()
        .and_then(|p| std::fs::canonicalize(p).ok())
        .map(|p| shell_quote(&p.to_string_lossy()))
        .unwrap_or_else(|| "chanmix".into())
}

fn shell_quote(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "/._-+".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The text of `workflow.toml`.
pub fn render(ws: &Workspace, points: &[&PointDir], rate: &Rate, exe: &str) -> String {
    let jobs = &ws.study.jobs;
    let threads = jobs.threads.max(1);
    // Estimated wall minutes per point on `threads` threads (a thread
    // beyond the first counted at 90 %).
    let minutes = |p: &PointDir| {
        let c = point_cost(&p.point, rate);
        c.core_seconds / (1.0 + 0.9 * (threads as f64 - 1.0)) / 60.0
    };
    // Classes by the values that decide the cost (all but the seed).
    let mut classes: BTreeMap<String, (Vec<(String, Value)>, f64)> = BTreeMap::new();
    for p in points {
        let values: Vec<(String, Value)> = p
            .point
            .statepoint
            .flat()
            .into_iter()
            .filter(|(k, _)| k != "seed")
            .collect();
        let key = format!("{values:?}");
        let m = minutes(p);
        let e = classes.entry(key).or_insert((values, 0.0));
        e.1 = e.1.max(m);
    }
    let max_minutes = jobs.max_walltime_hours * 60.0;
    // Short classes: one element, grouped. Long ones: by walltime rung.
    let mut short: Vec<&Vec<(String, Value)>> = Vec::new();
    let mut short_max: f64 = 0.0;
    let mut rungs: BTreeMap<u64, Vec<&Vec<(String, Value)>>> = BTreeMap::new();
    for (values, m) in classes.values() {
        if *m <= jobs.short_minutes {
            short.push(values);
            short_max = short_max.max(*m);
        } else {
            let want = (m * jobs.walltime_factor + SLACK_MINUTES).min(max_minutes);
            let rung = LADDER
                .iter()
                .copied()
                .find(|r| *r >= want)
                .unwrap_or(max_minutes)
                .min(max_minutes);
            rungs.entry(rung as u64).or_default().push(values);
        }
    }
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# row workflow of study `{}`, written by `chanmix study init` (chanmix {}).\n\
         # Regenerated by `chanmix study init` whenever the study changes; edit the\n\
         # study file, not this one. Walltimes are this machine's estimate x {} + {} min\n\
         # ({:.3e} / {:.3e} particle-steps/s per core in 2D / 3D, {}).\n\
         # Cluster-specific options (account, partition, --requeue) go into\n\
         # [default.action.submit_options.<cluster>] here or into row's clusters.toml.\n",
        ws.study.name,
        env!("CARGO_PKG_VERSION"),
        jobs.walltime_factor,
        SLACK_MINUTES,
        rate.rate_2d,
        rate.rate_3d,
        rate.source
    );
    t += "[workspace]\npath = \"workspace\"\nvalue_file = \"signac_statepoint.json\"\n\n";
    let mut first = true;
    let mut element = |t: &mut String,
                       comment: String,
                       resources: String,
                       group: String,
                       incl: &[&Vec<(String, Value)>]| {
        let _ = writeln!(t, "# {comment}");
        t.push_str("[[action]]\n");
        if first {
            let _ = writeln!(t, "name = \"record\"");
            let _ = writeln!(
                t,
                "command = {}",
                toml::Value::String(command(exe, " --record-only"))
            );
            t.push_str("products = [\"run.mcap\"]\n");
            first = false;
        } else {
            t.push_str("from = \"record\"\n");
        }
        t.push_str("[action.resources]\nprocesses.per_submission = 1\n");
        let _ = writeln!(t, "threads_per_process = {threads}");
        t.push_str(&resources);
        t.push_str("[action.group]\n");
        t.push_str(&group);
        for v in incl {
            t.push_str(&include(v));
        }
        t.push('\n');
    };
    if !short.is_empty() {
        let per = (short_max * jobs.walltime_factor).max(1.0);
        let size = ((jobs.group_minutes / per).floor() as usize).max(1);
        element(
            &mut t,
            format!("Short points (estimate up to {short_max:.1} min each): up to {size} per job."),
            format!(
                "walltime.per_directory = \"{}\"\n",
                walltime(per + SLACK_MINUTES / size as f64)
            ),
            format!("maximum_size = {size}\n"),
            &short,
        );
    }
    for (rung, incl) in &rungs {
        element(
            &mut t,
            format!(
                "Long points: one per job, walltime {}.",
                walltime(*rung as f64)
            ),
            format!("walltime.per_submission = \"{}\"\n", walltime(*rung as f64)),
            "maximum_size = 1\n".into(),
            incl,
        );
    }
    t += "# The analysis of recorded points (run-point on a recorded point only analyses it).\n";
    t += "[[action]]\nname = \"analyze\"\n";
    let _ = writeln!(t, "command = {}", toml::Value::String(command(exe, "")));
    t += "products = [\"analysis.json\"]\nprevious_actions = [\"record\"]\n";
    t += "[action.resources]\nprocesses.per_submission = 1\n";
    let _ = writeln!(t, "threads_per_process = {threads}");
    let _ = writeln!(
        t,
        "walltime.per_directory = \"{}\"",
        walltime(ANALYZE_MINUTES as f64)
    );
    let _ = writeln!(t, "[action.group]\nmaximum_size = {ANALYZE_GROUP}");
    t
}
