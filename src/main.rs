use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    restore_sigpipe();
    let cli = rayflow::cli::Cli::parse();
    if let Err(e) = init_log(cli.log.as_deref()) {
        eprintln!("error: {e}");
        return ExitCode::from(1);
    }
    match rayflow::commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", rayflow::commands::error_message(&e));
            ExitCode::from(1)
        }
    }
}

/// `--log FILTER`: the library's tracing events at or above the filter's levels go to
/// stderr as their bare messages (the lines read as the plain output around them). Without
/// the flag no subscriber is installed and the events cost nothing.
fn init_log(filter: Option<&str>) -> Result<(), String> {
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    let Some(filter) = filter else {
        return Ok(());
    };
    let targets: tracing_subscriber::filter::Targets = filter
        .parse()
        .map_err(|e| format!("--log '{filter}': {e}"))?;
    let lines = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .without_time()
        .with_level(false)
        .with_target(false);
    tracing_subscriber::registry()
        .with(targets)
        .with(lines)
        .try_init()
        .map_err(|e| format!("--log: {e}"))
}

/// The Rust runtime ignores SIGPIPE, so printing into a closed pipe (`rayflow compare … |
/// head -3`) panicked inside `println!`. Command-line tools end quietly there instead: give
/// SIGPIPE back its default action.
#[cfg(unix)]
fn restore_sigpipe() {
    // SAFETY: called first thing in `main`, before any other thread exists; SIG_DFL is a
    // valid disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn restore_sigpipe() {}
