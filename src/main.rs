//! The `chanmix` binary: parse, dispatch, print errors, exit with the
//! documented code (`chanmix --help` lists them).

use clap::Parser;

fn main() {
    // Die quietly on a closed pipe (`chanmix info run.mcap | head`), as
    // command-line tools do, instead of panicking in `println!`.
    // SAFETY: setting a signal's disposition to its default before any
    // thread is started has no preconditions.
    // A file size limit (ulimit -f) ends a write with EFBIG, a clean
    // error that keeps the partial, instead of killing the process.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let cli = chanmix::cli::Cli::parse();
    std::process::exit(chanmix::cli::main(cli));
}
