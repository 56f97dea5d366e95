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
    // Rebuild when HEAD moves: HEAD itself and the branch it names.
    println!("cargo:rerun-if-changed=.git/HEAD");
    if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"]) {
        println!("cargo:rerun-if-changed=.git/{r}");
    }
}
