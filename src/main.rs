use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = rayflow::cli::Cli::parse();
    match rayflow::commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", rayflow::commands::error_message(&e));
            ExitCode::from(1)
        }
    }
}
