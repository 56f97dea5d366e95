//! Embeds the git commit the binary is built from (`CHANMIX_COMMIT`), so
//! that a report or a recording can say exactly which chanmix made it.
//! Outside a git checkout (a crate tarball) it is "unknown".

use std::process::Command;

fn main() {
    let git = |args: &[&str]| -> Option<String> {
        let o = Command::new("git").args(args).output().ok()?;
        o.status
            .success()
            .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=CHANMIX_COMMIT={commit}");
    // Rebuild when HEAD moves: HEAD itself and the branch it names, where
    // git keeps them (in a worktree `.git` is a file, and a path under it
    // that does not exist would make cargo rerun this on every build).
    if let Some(head) = git(&["rev-parse", "--git-path", "HEAD"]) {
        println!("cargo:rerun-if-changed={head}");
    }
    if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"]) {
        if let Some(p) = git(&["rev-parse", "--git-path", &r]) {
            println!("cargo:rerun-if-changed={p}");
        }
    }
}
