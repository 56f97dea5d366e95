//! The `chanmix` binary: parse, dispatch, print errors.

use clap::Parser;

fn main() {
    let args = chanmix::cli::Cli::parse();
    if let Err(e) = chanmix::cli::dispatch(args) {
        eprintln!("Error: {e:#}");
        std::process::exit(1);
    }
}
