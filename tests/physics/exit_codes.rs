//! Every documented exit code of the binary, each from a real failure of
//! its kind (README "Exit codes"): 0 success, 1 run failed, 2 bad input,
//! 3 corrupt or truncated recording, 4 verification mismatch, 5 output
//! locked by another process, 75 stopped early and resumable (130, the
//! abort by a SIGINT after a stop signal, is in tests/e2e/stop.rs).

#[path = "../common/rec.rs"]
mod rec;

use chanmix::record::wire::{decode, encode, DiagnosticsMsg};
use rec::*;
use std::ffi::OsStr;

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

#[test]
fn each_exit_code_from_a_real_failure() {
    let dir = TmpDir::new("exit-codes");
    let r = reference(20_000);

    // 0: success.
    chanmix(["params", "--reynolds", "300"]).ok();

    // 1: the run failed (a blow-up: dt far above t_c/10, forced).
    chanmix([
        "run",
        "--preset",
        "quick-2d",
        "--force",
        "--quiet",
        "--steps",
        "100",
        "--set",
        "numerics.dt=1e-4",
    ])
    .fails(1, &["simulation blew up at step", "left the domain"]);

    // 2: bad input: a config value, an option, a usage error (clap's own
    // code is 2 as well), a file that is not a recording.
    chanmix(["run", "--preset", "quick-2d", "--set", "material.radius=0"])
        .fails(2, &["material.radius = 0 is out of range", "> 0"]);
    chanmix(["run", "--threads", "0", "--steps", "1"]).fails(2, &["--threads = 0"]);
    chanmix([os("analyze"), r.as_os_str(), os("--ny"), os("1")]).fails(2, &["--ny = 1"]);
    chanmix([
        os("record"),
        os("--max-wall"),
        os("soon"),
        os("-o"),
        dir.join("x.mcap").as_os_str(),
    ])
    .fails(2, &["not a duration"]);
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "not a recording").unwrap();
    chanmix([os("info"), text.as_os_str()]).fails(2, &["not an MCAP file"]);

    // 3: corrupt or truncated.
    let bytes = std::fs::read(&r).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let o =
        chanmix([os("replay"), cut.as_os_str(), os("--verify")]).fails(3, &["truncated at byte"]);
    assert!(o.stderr.contains("chanmix recover"), "{}", o.stderr);

    // 4: verification mismatch (a recorded diagnostics message altered, its
    // chunk's CRC recomputed, so only re-simulation can tell).
    let bad = dir.join("tampered.mcap");
    rewrite(
        &r,
        &bad,
        |m| {
            if m.topic == "/diagnostics" && step_of(m) == 5_000 {
                let mut d: DiagnosticsMsg = decode(&m.data).unwrap();
                d.wall_hits += 1;
                m.data = encode(&d);
            }
            true
        },
        |m| m.topic == "/checkpoint",
    );
    chanmix([os("replay"), bad.as_os_str(), os("--verify")])
        .fails(4, &["MISMATCH at step 5000", "/diagnostics"]);

    // 5: another process holds the output's lock.
    let out = dir.join("busy.mcap");
    let held = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(partial_of(&out))
        .unwrap();
    held.try_lock().unwrap();
    chanmix([
        os("record"),
        os("--steps"),
        os("10"),
        os("--quiet"),
        os("-o"),
        out.as_os_str(),
    ])
    .fails(5, &["another process is writing", "busy.mcap.partial"]);
    drop(held);

    // 75: stopped early, resumable (a wall-time limit already reached).
    let out = dir.join("short.mcap");
    let o = chanmix([
        os("record"),
        os("--steps"),
        os("20000"),
        os("--quiet"),
        os("--max-wall"),
        os("0"),
        os("-o"),
        out.as_os_str(),
    ]);
    let o = o.fails(
        75,
        &["stopped at step 64", "wall-time limit", "chanmix resume"],
    );
    assert!(!o.stderr.contains("Error"), "{}", o.stderr);
    chanmix([os("resume"), partial_of(&out).as_os_str(), os("--quiet")]).ok();
    assert_same_messages(&r, &out);
}

/// The finding scripts' bad inputs (2026-12-20 F10, F15), through the
/// binary: each is refused with exit 2 by an error naming the input at
/// fault, its value in a compact form and a limit, never a later quantity
/// derived from it, the text of an internal override, or 300 digits.
#[test]
fn config_errors_name_the_input_at_fault() {
    let run = |set: &str| {
        chanmix([
            "run", "--preset", "quick-2d", "--steps", "2", "--quiet", "--set", set,
        ])
    };
    let long_number = |s: &str| {
        s.split(|c: char| !c.is_ascii_digit())
            .any(|run| run.len() > 20)
    };
    // F10: a skin that made every pair a neighbour candidate.
    let r = run("numerics.skin=1e308").fails(2, &["numerics.skin = 1e308", "at most 10"]);
    assert!(!long_number(&r.stderr), "{}", r.stderr);
    for (set, named, not) in [
        (
            "turbulence.tracer_every=0",
            "turbulence.tracer_every = 0 is out of range: must be >= 1",
            "burn_in",
        ),
        (
            "material.radius=1e-300",
            "material.radius = 1e-300 is out of range",
            "damping",
        ),
        (
            "turbulence.reynolds=1e-300",
            "turbulence.reynolds = 1e-300 is out of range: must be >= 3.41",
            "000000000000",
        ),
    ] {
        let r = run(set).fails(2, &[named]);
        assert!(!r.stderr.contains(not), "{set}: {}", r.stderr);
        assert!(!long_number(&r.stderr), "{set}: {}", r.stderr);
    }
    // `params` sets its options as numbers and names them, not the keys.
    for (args, named) in [
        (
            ["--reynolds", "1e308"],
            "--reynolds = 1e308 is out of range: must be at most 1e5",
        ),
        (
            ["--dt", "nan"],
            "--dt = NaN is out of range: must be a finite number",
        ),
        (["--dt", "0"], "--dt = 0 is out of range: must be > 0"),
        (
            ["--rho-v", "0.9"],
            "--rho-v = 0.9 is out of range: must be in (0, 0.55]",
        ),
    ] {
        let r = chanmix(["params", args[0], args[1]]).fails(2, &[named]);
        for not in [
            "invalid type",
            "burn_in",
            "numerics.",
            "turbulence.",
            "particles.",
        ] {
            assert!(!r.stderr.contains(not), "{args:?}: {}", r.stderr);
        }
    }
}

#[test]
fn the_readme_and_the_help_list_the_one_table_of_exit_codes() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let table: Vec<i32> = readme
        .lines()
        .skip_while(|l| !l.starts_with("| code | meaning |"))
        .skip(2)
        .take_while(|l| l.starts_with("| "))
        .map(|l| l[2..].split(' ').next().unwrap().parse().unwrap())
        .collect();
    let codes: Vec<i32> = chanmix::error::EXIT_CODES.iter().map(|c| c.0).collect();
    assert_eq!(table, codes, "README's exit-code table");
    let help = chanmix(["--help"]).ok().stdout;
    for (c, m) in chanmix::error::EXIT_CODES {
        assert!(
            help.contains(&format!("{c} {m}")),
            "--help lacks {c}: {help}"
        );
    }
    for k in [
        chanmix::ErrorKind::Failed,
        chanmix::ErrorKind::BadInput,
        chanmix::ErrorKind::Corrupt,
        chanmix::ErrorKind::Mismatch,
        chanmix::ErrorKind::Busy,
        chanmix::ErrorKind::Stopped,
    ] {
        assert!(codes.contains(&k.exit_code()), "{k:?}");
    }
}
