//! `chanmix study`: a parameter sweep as a signac/row workspace —
//! `init` lays it out (or, with `--dry-run`, prices it), `run` runs its
//! unfinished points on this machine, `run-point` runs given points (the
//! command of row's actions), `status` says where every point stands.

use super::{thread_pool, StopArgs};
use crate::lifecycle::StopFlag;
use crate::study::cost::{human_seconds, point_cost, Rate};
use crate::study::workspace::{PointDir, StateKind};
use crate::study::{
    run_point, PointOptions, PointOutcome, PointState, StudyFile, StudyStopped, Workspace,
};
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};

/// Options of `chanmix study`.
#[derive(Args, Debug)]
pub struct StudyArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: StudyCommand,
}

/// Subcommands of `chanmix study`.
#[derive(Subcommand, Debug)]
pub enum StudyCommand {
    /// Lay out the workspace of a study file (signac project + row workflow).
    Init(InitArgs),
    /// Run every unfinished point here, longest first, N at a time.
    Run(StudyRunArgs),
    /// Start, resume or finish the given point directories (row's action command).
    RunPoint(RunPointArgs),
    /// Where every point stands: complete, running, stopped, failed, not started.
    Status(StatusArgs),
    /// The reproduction report: each claim of the paper checked against
    /// the study's analysed points (report.html, report.md, CSV, JSON, SVG).
    Report(ReportArgs),
    /// One axis against its reference value, group by group: every measure
    /// with its seed error under each value, z and agree/differ (the
    /// integrator convergence table: --by numerics.integrator).
    Compare(CompareArgs),
    /// Copy every complete point's results (state point, status, log,
    /// analysis; no recording) into DIR: a workspace that `study status`
    /// and `study report` read, small enough to commit or send. Run again
    /// to add the points completed since.
    Results(ResultsArgs),
    /// Fill this workspace's points that have not started with the results
    /// of another workspace's (or results copy's) complete points of the
    /// same inputs: the same configuration, run length and analysis, as a
    /// point's analysis records them, whatever the two studies' state
    /// points. No recording is copied; nothing of a run is replaced.
    Import(ImportArgs),
}

/// Options of `chanmix study import`.
#[derive(Args, Debug)]
pub struct ImportArgs {
    /// Where the results come from: a workspace or a `study results` copy.
    pub from: PathBuf,
    /// The workspace whose points take them.
    #[arg(long = "into", value_name = "WORKSPACE")]
    pub into: PathBuf,
}

/// Options of `chanmix study results`.
#[derive(Args, Debug)]
pub struct ResultsArgs {
    /// The workspace.
    pub workspace: PathBuf,
    /// The results directory (new, or one this command made).
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub out: PathBuf,
}

/// Options of `chanmix study compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The workspace (unfinished points are listed and left out).
    pub workspace: PathBuf,
    /// The axis to compare along: a state-point key with two or more values
    /// (e.g. numerics.integrator, physics.contacts, numerics.dt).
    #[arg(long, value_name = "KEY")]
    pub by: String,
    /// The value the others are compared with (default: the first the
    /// study file lists).
    #[arg(long, value_name = "VALUE")]
    pub reference: Option<String>,
    /// Also write compare.md, compare.csv and compare.json into this
    /// directory (created; those files in it are replaced).
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// What to print: the Markdown tables, or the JSON.
    #[arg(long, default_value = "text", value_parser = ["text", "json"])]
    pub format: String,
}

/// Options of `chanmix study report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The workspace (finished or not: unfinished points are listed and left out).
    pub workspace: PathBuf,
    /// The output directory (created; files in it are replaced).
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub out: PathBuf,
}

/// Options of `chanmix study init`.
#[derive(Args, Debug)]
pub struct InitArgs {
    /// The study file (TOML), e.g. studies/quick.toml.
    pub study: PathBuf,
    /// The workspace directory to lay out.
    #[arg(
        short = 'w',
        long = "workspace",
        value_name = "DIR",
        required_unless_present = "dry_run"
    )]
    pub workspace: Option<PathBuf>,
    /// Print the points and their estimated cost; write nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Change a workspace made from another study file (products of
    /// changed points are moved aside, never deleted).
    #[arg(long)]
    pub force: bool,
    /// Output format of the dry run.
    #[arg(long, default_value = "text", value_parser = ["text", "json"])]
    pub format: String,
}

/// Options of `chanmix study run`.
#[derive(Args, Debug)]
pub struct StudyRunArgs {
    /// The workspace.
    pub workspace: PathBuf,
    /// Points run at once (default: cores / threads-per-job).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize)]
    pub jobs: Option<usize>,
    /// Threads of each point.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize, default_value_t = 1)]
    pub threads_per_job: usize,
    /// Only these points (job ids or unique prefixes).
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Graceful stop of every point on a wall-time limit.
    #[command(flatten)]
    pub stop: StopArgs,
}

/// Options of `chanmix study run-point`.
#[derive(Args, Debug)]
pub struct RunPointArgs {
    /// Point directories (WORKSPACE/workspace/<id>), or their names with --in.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// The directories are named relative to this one (row passes the
    /// names of its workspace's directories: `--in {workspace_path}`).
    #[arg(long = "in", value_name = "DIR")]
    pub within: Option<PathBuf>,
    /// Worker threads.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize)]
    pub threads: Option<usize>,
    /// Run although the memory estimate exceeds what the machine has.
    #[arg(long)]
    pub force: bool,
    /// Record only (row's `record` action); the analysis is left for later.
    #[arg(long)]
    pub record_only: bool,
    /// Graceful stop on a wall-time limit (ACTION_WALLTIME_IN_MINUTES and
    /// SLURM_JOB_END_TIME are honoured as well).
    #[command(flatten)]
    pub stop: StopArgs,
}

/// Options of `chanmix study status`.
#[derive(Args, Debug)]
pub struct StatusArgs {
    /// The workspace.
    pub workspace: PathBuf,
    /// Output format.
    #[arg(long, default_value = "text", value_parser = ["text", "json"])]
    pub format: String,
}

/// Runs `chanmix study`.
pub fn run(a: StudyArgs) -> Result<()> {
    match a.command {
        StudyCommand::Init(a) => init(a),
        StudyCommand::Run(a) => run_all(a),
        StudyCommand::RunPoint(a) => run_points(a),
        StudyCommand::Status(a) => status(a),
        StudyCommand::Report(a) => report(a),
        StudyCommand::Compare(a) => compare(a),
        StudyCommand::Results(a) => results(a),
        StudyCommand::Import(a) => import(a),
    }
}

fn import(a: ImportArgs) -> Result<()> {
    let src = Workspace::open(&a.from)?;
    let into = Workspace::open(&a.into)?;
    let r = crate::study::results::import_results(&src, &into)?;
    for (to, from) in &r.imported {
        println!(
            "{}: the results of {} of {}",
            &to[..8.min(to.len())],
            &from[..8.min(from.len())],
            a.from.display()
        );
    }
    for line in &r.refused {
        eprintln!("left alone: {line}");
    }
    println!(
        "imported {} point(s) into {}; {} complete already, {} with no point of the same inputs in {}, {} left alone",
        r.imported.len(),
        a.into.display(),
        r.complete,
        r.unmatched,
        a.from.display(),
        r.refused.len()
    );
    Ok(())
}

fn results(a: ResultsArgs) -> Result<()> {
    let ws = Workspace::open(&a.workspace)?;
    let c = crate::study::results::copy_results(&ws, &a.out)?;
    println!(
        "copied the results of {} complete point(s) into {} ({:.1} MB, no recordings); {} point(s) not complete yet, for a later `chanmix study results`",
        c.copied,
        a.out.display(),
        c.bytes as f64 / 1e6,
        c.left
    );
    Ok(())
}

fn compare(a: CompareArgs) -> Result<()> {
    use crate::report::compare;
    let ws = Workspace::open(&a.workspace)?;
    let c = compare::compare(&ws, &a.by, a.reference.as_deref())?;
    let md = compare::markdown(&c);
    let json = serde_json::to_string_pretty(&c).expect("comparison serialises");
    if let Some(dir) = &a.out {
        let out = crate::output::OutputDir::make(dir)?;
        crate::output::write_file(&dir.join("compare.md"), md.as_bytes())?;
        crate::output::write_file(&dir.join("compare.csv"), compare::csv(&c).as_bytes())?;
        crate::output::write_file(&dir.join("compare.json"), json.as_bytes())?;
        out.keep();
    }
    if a.format == "json" {
        println!("{json}");
    } else {
        print!("{md}");
        if let Some(dir) = &a.out {
            println!(
                "\nwrote compare.md, compare.csv and compare.json into {}",
                dir.display()
            );
        }
    }
    Ok(())
}

fn report(a: ReportArgs) -> Result<()> {
    let ws = Workspace::open(&a.workspace)?;
    let r = crate::report::build(&ws)?;
    let toml = std::fs::read_to_string(a.workspace.join(crate::study::workspace::STUDY_FILE))
        .unwrap_or_default();
    let files = crate::report::write(&r, &toml, &a.out)?;
    println!(
        "study {}: {} points ({}); claims: {}",
        r.study,
        r.points.len(),
        r.states
            .iter()
            .map(|(k, v)| format!("{v} {k}"))
            .collect::<Vec<_>>()
            .join(", "),
        crate::report::Verdict::tally(&r.claims)
    );
    for c in &r.claims {
        println!(
            "  {}. {} — {}: {}",
            c.number,
            c.title,
            c.verdict.word(),
            c.why
        );
    }
    let excluded: Vec<&crate::report::PointRow> =
        r.points.iter().filter(|p| p.excluded.is_some()).collect();
    if !excluded.is_empty() {
        println!("{} point(s) left out:", excluded.len());
        for p in excluded {
            println!(
                "  {} {}: {}",
                &p.id[..8.min(p.id.len())],
                p.label,
                p.excluded.as_deref().unwrap_or("")
            );
        }
    }
    println!(
        "wrote {} files into {} (open {})",
        files.len(),
        a.out.display(),
        a.out.join("report.html").display()
    );
    Ok(())
}

fn init(a: InitArgs) -> Result<()> {
    // Parse first, act later: a study file with an error is refused before
    // the machine is measured (about 7 s the first time).
    let study = StudyFile::read(&a.study).map_err(crate::Error::from)?;
    let dir = a.study.parent().unwrap_or(Path::new("."));
    let points = study
        .points(dir)
        .map_err(|e| crate::Error::from(e.in_file(&a.study)))?;
    let rate = crate::bench::machine_rate(|| {
        eprintln!("measuring this machine's speed for the cost estimate (paper-2d and paper-3d, one thread; cached for next time) ...")
    })?;
    if a.dry_run {
        return dry_run(&study, &points, &rate, &a.format);
    }
    let root = a.workspace.expect("clap requires -w without --dry-run");
    let (ws, rep) =
        crate::study::init(&a.study, &root, a.force, &rate).map_err(crate::Error::from)?;
    eprintln!(
        "workspace {}: {} points ({} new, {} unchanged{})",
        root.display(),
        rep.created + rep.unchanged + rep.changed.len(),
        rep.created,
        rep.unchanged,
        if rep.changed.is_empty() {
            String::new()
        } else {
            format!(
                ", {} changed: their earlier products moved into superseded-N/",
                rep.changed.len()
            )
        }
    );
    for e in &rep.extra {
        eprintln!("note: point {e} is not in this study; its directory is kept");
    }
    if !rep.reanalyse.is_empty() {
        eprintln!(
            "{} point(s) were analysed with another [analysis] or run.steady_after: their analysis.json moved to analysis.json.old-N; `chanmix study run` (or row's analyze action) analyses their recordings again",
            rep.reanalyse.len()
        );
    }
    eprintln!(
        "next: chanmix study run {0}    (here), or: cd {0} && row submit    (through row)",
        ws.root.display()
    );
    Ok(())
}

fn dry_run(
    study: &StudyFile,
    points: &[crate::study::Point],
    rate: &Rate,
    format: &str,
) -> Result<()> {
    let costs: Vec<_> = points.iter().map(|p| point_cost(p, rate)).collect();
    if format == "json" {
        let rows: Vec<serde_json::Value> = points
            .iter()
            .zip(&costs)
            .map(|(p, c)| {
                serde_json::json!({
                    "id": p.id,
                    "statepoint": serde_json::from_str::<serde_json::Value>(&p.statepoint.to_json()).unwrap_or_default(),
                    "steps": c.steps,
                    "particles": c.particles,
                    "particle_steps": c.particle_steps,
                    "core_hours": c.core_seconds / 3600.0,
                })
            })
            .collect();
        let total: f64 = costs.iter().map(|c| c.core_seconds).sum::<f64>() / 3600.0;
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "study": study.name,
                "rate": rate,
                "points": rows,
                "total_core_hours": total,
            }))?
        );
        return Ok(());
    }
    let keys = study.axis_keys();
    let mut header = vec!["id".to_string()];
    header.extend(keys.iter().cloned());
    header.extend(["steps", "N", "particle-steps", "core-hours"].map(String::from));
    println!("| {} |", header.join(" | "));
    println!("|{}", "---|".repeat(header.len()));
    for (p, c) in points.iter().zip(&costs) {
        let mut row = vec![p.id[..8].to_string()];
        row.extend(
            keys.iter()
                .map(|k| p.statepoint.get(k).map(|v| v.display()).unwrap_or_default()),
        );
        row.push(c.steps.to_string());
        row.push(format!("{:.0}", c.particles));
        row.push(format!("{:.3e}", c.particle_steps));
        row.push(crate::text::sig(c.core_seconds / 3600.0, 3));
        println!("| {} |", row.join(" | "));
    }
    println!();
    for d in [2usize, 3] {
        let sel: Vec<_> = points
            .iter()
            .zip(&costs)
            .filter(|(p, _)| p.cfg.dim().n() == d)
            .collect();
        if sel.is_empty() {
            continue;
        }
        let ch: f64 = sel.iter().map(|(_, c)| c.core_seconds).sum::<f64>() / 3600.0;
        let ps: f64 = sel.iter().map(|(_, c)| c.particle_steps).sum();
        println!(
            "{d}D: {} points, {ps:.3e} particle-steps, {ch:.1} core-hours",
            sel.len()
        );
    }
    let total: f64 = costs.iter().map(|c| c.core_seconds).sum();
    println!(
        "total: {} points, {:.1} core-hours ({} on 2 cores); rate {:.3e} (2D) / {:.3e} (3D) particle-steps/s per core from {}",
        points.len(),
        total / 3600.0,
        human_seconds(total / 2.0),
        rate.rate_2d,
        rate.rate_3d,
        rate.source
    );
    Ok(())
}

fn open_points(root: &Path) -> Result<(Workspace, Vec<PointDir>)> {
    let ws = Workspace::open(root).map_err(crate::Error::from)?;
    let pts = ws.points().map_err(crate::Error::from)?;
    Ok((ws, pts))
}

fn status(a: StatusArgs) -> Result<()> {
    let rate = Rate::current();
    let ws = Workspace::open(&a.workspace).map_err(crate::Error::from)?;
    let st = ws.status(&rate).map_err(crate::Error::from)?;
    let count = |k: StateKind| st.iter().filter(|s| s.state.kind() == k).count();
    let left: f64 = st.iter().map(|s| s.core_seconds_left).sum();
    if a.format == "json" {
        let mut totals = serde_json::Map::new();
        for k in StateKind::ALL {
            totals.insert(k.word().replace(' ', "_"), count(k).into());
        }
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "study": ws.study.name,
                "points": st,
                "totals": totals,
                "core_hours_left": left / 3600.0,
                "rate": rate,
            }))?
        );
        return Ok(());
    }
    println!("| id | point | state | steps |");
    println!("|---|---|---|---|");
    for s in &st {
        let state = match &s.state {
            PointState::Running { step } => format!(
                "running, at step {step} of {} ({:.1} %)",
                s.target,
                100.0 * *step as f64 / s.target as f64
            ),
            PointState::Stopped { step, reason } => format!(
                "stopped at step {step} of {} ({:.1} %){}",
                s.target,
                100.0 * *step as f64 / s.target as f64,
                reason
                    .as_ref()
                    .map(|r| format!(": {r}"))
                    .unwrap_or_default()
            ),
            PointState::Failed { step, error } => format!(
                "FAILED{}: {error}",
                step.map(|x| format!(" at step {x}")).unwrap_or_default()
            ),
            PointState::Corrupt { error } => {
                format!("CORRUPT recording: {error} (run-point recovers or restarts it)")
            }
            PointState::Recorded { note: None } => "recorded, not analysed".into(),
            PointState::Recorded { note: Some(why) } => {
                format!("recorded, needs analysis: {why} (run-point analyses it again from the recording)")
            }
            PointState::Inconsistent { error } => format!(
                "INCONSISTENT (not used; run-point refuses it): {error}; repair: restore the file, or `chanmix study init STUDY.toml -w {} --force`",
                a.workspace.display()
            ),
            other => other.word().into(),
        };
        println!("| {} | {} | {state} | {} |", &s.id[..8], s.label, s.target);
    }
    println!(
        "\n{} points: {} complete, {} recorded, {} running, {} stopped, {} failed, {} corrupt, {}{} not started; about {:.2} core-hours left ({})",
        st.len(),
        count(StateKind::Complete),
        count(StateKind::Recorded),
        count(StateKind::Running),
        count(StateKind::Stopped),
        count(StateKind::Failed),
        count(StateKind::Corrupt),
        match count(StateKind::Inconsistent) {
            0 => String::new(),
            n => format!("{n} inconsistent, "),
        },
        count(StateKind::NotStarted),
        left / 3600.0,
        rate.source
    );
    Ok(())
}

fn run_points(a: RunPointArgs) -> Result<()> {
    let stop = StopFlag::on_signals()?;
    let deadline = a.stop.deadline()?;
    let pool = thread_pool(a.threads)?;
    let opts = PointOptions {
        stop: Some(stop.clone()),
        deadline,
        force: a.force,
        record_only: a.record_only,
    };
    let (mut failed, mut stopped, mut busy) = (0usize, None, Vec::new());
    // The failures' errors: when all are of one kind (a refused point: 2),
    // the exit code says that kind.
    let mut errors: Vec<crate::Error> = Vec::new();
    for dir in &a.dirs {
        if stop.requested().is_some() || opts.deadline.as_ref().is_some_and(|d| d.passed()) {
            eprintln!("{}: not started (stop requested)", dir.display());
            continue;
        }
        let dir = match &a.within {
            Some(w) => w.join(dir),
            None => dir.clone(),
        };
        let dir = &dir;
        let (ws, p) = match Workspace::of_point(dir) {
            Ok(x) => x,
            Err(e) => {
                eprintln!("Error: {e}");
                failed += 1;
                errors.push(e.into());
                continue;
            }
        };
        eprintln!("{}: {}", p.point.id, p.label());
        match pool.install(|| run_point(&ws, &p, &opts)) {
            Ok(PointOutcome::AlreadyComplete) => {
                eprintln!("{}: complete already, nothing to do", p.point.id)
            }
            Ok(PointOutcome::AlreadyRecorded) => {
                eprintln!("{}: recorded already, nothing to do", p.point.id)
            }
            Ok(PointOutcome::Recorded { from_step, seconds }) => eprintln!(
                "{}: recorded ({}in {seconds:.1} s); the analysis is left for later",
                p.point.id,
                if from_step == 0 {
                    String::new()
                } else {
                    format!("resumed at step {from_step}, ")
                }
            ),
            Ok(PointOutcome::Busy) => {
                eprintln!(
                    "{}: skipped: another runner holds its lock (it is being run)",
                    p.point.id
                );
                busy.push(format!("{} ({})", p.point.id, p.label()));
            }
            Ok(PointOutcome::Completed { from_step, seconds }) => eprintln!(
                "{}: complete ({} in {seconds:.1} s)",
                p.point.id,
                if from_step == 0 {
                    "recorded and analysed".to_string()
                } else if from_step >= p.point.target {
                    "analysed; the recording was complete already".to_string()
                } else {
                    format!("resumed at step {from_step}, recorded and analysed")
                }
            ),
            Ok(PointOutcome::Stopped(s)) => {
                eprintln!(
                    "{}: stopped at step {} ({}); run-point resumes it",
                    p.point.id, s.step, s.reason
                );
                stopped = Some(s);
            }
            Err(e) => {
                eprintln!("{}: FAILED: {}", p.point.id, crate::error::chain(&e));
                failed += 1;
                errors.push(e);
            }
        }
    }
    if let Some(s) = stopped {
        return Err(crate::Error::Stopped(s).into());
    }
    if failed > 0 {
        let what = format!(
            "{failed} of {} points failed (see their point.log)",
            a.dirs.len()
        );
        let kind = errors.first().map(|e| e.kind());
        if failed == errors.len() && errors.iter().all(|e| Some(e.kind()) == kind) {
            let e = errors.pop().expect("a failure");
            return Err(anyhow::Error::from(e).context(what));
        }
        anyhow::bail!(what);
    }
    if !busy.is_empty() {
        // Not done here: exit 5, so that a runner never counts it as complete.
        return Err(crate::Error::from(crate::error::StudyError::Busy {
            what: format!(
                "{} of {} points not run: another process holds their lock (they are being run elsewhere)",
                busy.len(),
                a.dirs.len()
            ),
            points: busy,
        })
        .into());
    }
    Ok(())
}

fn run_all(a: StudyRunArgs) -> Result<()> {
    use crate::study::runner::{run_all, Event, RunAllOptions};
    let stop = StopFlag::on_signals()?;
    let deadline = a.stop.deadline()?;
    if a.threads_per_job == 0 {
        return Err(crate::error::OutOfRange::new("--threads-per-job", 0, "must be >= 1").into());
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = a.jobs.unwrap_or((cores / a.threads_per_job).max(1));
    if jobs == 0 {
        return Err(crate::error::OutOfRange::new("--jobs", 0, "must be >= 1").into());
    }
    let rate = Rate::current();
    let (ws, pts) = open_points(&a.workspace)?;
    let opts = RunAllOptions {
        jobs,
        threads_per_job: a.threads_per_job,
        only: a.only.clone(),
        exe: std::env::current_exe().context("cannot find the chanmix executable")?,
        deadline,
    };
    let pb = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let pb = indicatif::ProgressBar::new(0);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "study [{elapsed_precise}] {bar:40} {pos}/{len} points {msg}",
            )
            .expect("valid template"),
        );
        pb
    };
    // What the runner says reaches stderr whether or not the bar is drawn
    // (indicatif's `println` prints nothing when the bar is hidden: --quiet,
    // or stderr not a terminal).
    let say = |m: String| pb.suspend(|| eprintln!("{m}"));
    let sum = run_all(pts, &opts, &rate, &stop, |e| match e {
        Event::Plan {
            total,
            complete,
            to_run,
            elsewhere,
        } => {
            pb.set_length(total as u64);
            pb.set_position(complete as u64);
            eprintln!(
                "study {}: {to_run} of {total} points to run, {jobs} at a time with {} thread(s) each{}",
                ws.study.name,
                a.threads_per_job,
                if elsewhere == 0 {
                    String::new()
                } else {
                    format!("; {elsewhere} running elsewhere (left alone)")
                }
            );
        }
        Event::Stopping => {
            say("stopping: asking the running points to stop at their next step".into())
        }
        Event::Complete { .. } => pb.inc(1),
        Event::Failed { id, why, log } => {
            say(format!("{id}: failed ({why}); see {}", log.display()))
        }
        Event::Progress {
            running,
            core_seconds_left,
        } => pb.set_message(format!(
            "({running} running, core-time left ~{})",
            human_seconds(core_seconds_left)
        )),
    })
    .map_err(crate::Error::from)?;
    pb.finish_and_clear();
    let (complete, total) = (sum.complete, sum.total);
    eprintln!(
        "study {}: {complete} of {total} points complete, {} running elsewhere, {} stopped, {} failed",
        ws.study.name,
        sum.elsewhere.len(),
        sum.stopped.len(),
        sum.failed.len()
    );
    if !sum.failed.is_empty() {
        anyhow::bail!(
            "{} points failed: {} (see `chanmix study status {}`)",
            sum.failed.len(),
            sum.failed.join(", "),
            a.workspace.display()
        );
    }
    if !sum.stopped.is_empty() || sum.asked_to_stop {
        return Err(crate::Error::StudyStopped(StudyStopped {
            stopped: sum.stopped.len(),
        })
        .into());
    }
    if !sum.elsewhere.is_empty() {
        return Err(crate::Error::from(crate::error::StudyError::Busy {
            what: format!(
                "study {}: {complete} of {total} points complete, {} running elsewhere (another process holds their lock; `chanmix study status {}` shows them, and `chanmix study run` again finishes what they leave)",
                ws.study.name,
                sum.elsewhere.len(),
                a.workspace.display()
            ),
            points: sum.elsewhere,
        })
        .into());
    }
    Ok(())
}
