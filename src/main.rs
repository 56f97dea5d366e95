//! The `chanmix` binary: parse, dispatch, print errors, exit with the
//! documented code (`chanmix --help` lists them).

use clap::Parser;

fn main() {
    let cli = chanmix::cli::Cli::parse();
    std::process::exit(chanmix::cli::main(cli));
}
