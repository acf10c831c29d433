use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = rayflow::cli::Cli::parse();
    match rayflow::commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
