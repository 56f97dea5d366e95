//! Installing the third-party programs that reader and browser tests run
//! (ParaView, chromium) from Debian's archive, so that `.ci/run` needs no
//! set-up step; and the rule for when that is impossible.

use std::path::Path;
use std::process::Command;

/// Installs the Debian `packages` unless every one of `provides` exists
/// (apt, as root; with their recommends if `recommends`: a browser wants
/// its fonts, ParaView's interpreter not its GUI).
pub fn install(packages: &[&str], provides: &[&str], recommends: bool) -> Result<(), String> {
    // The reader and browser tests run side by side in one binary, and
    // two apt-get at once fail on dpkg's lock: one install at a time.
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let present = || provides.iter().all(|p| Path::new(p).exists());
    if present() {
        return Ok(());
    }
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err(format!(
            "not root: cannot apt-get install {}",
            packages.join(" ")
        ));
    }
    let st = Command::new("sh")
        .args([
            "-c",
            &format!(
                "apt-get update -q >/dev/null 2>&1; DEBIAN_FRONTEND=noninteractive apt-get install -y -q {}{} >/dev/null",
                if recommends { "" } else { "--no-install-recommends " },
                packages.join(" ")
            ),
        ])
        .status()
        .map_err(|e| e.to_string())?;
    if st.success() && present() {
        Ok(())
    } else {
        Err(format!("apt-get install {} failed", packages.join(" ")))
    }
}

/// What a test does when its program cannot be installed: says so loudly,
/// and fails under CI (`CI=true`) rather than pass without running.
pub fn not_run(what: &str, why: &str) {
    let msg = format!("\n\n*** {what} NOT RUN: {why} ***\n\n");
    eprintln!("{msg}");
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{msg}(CI=true: refusing to pass without running)"
    );
}
