//! `rayflow bench`: run a suite of scenes × variants × budgets × repetitions against
//! references and report time against error (DESIGN.md §8).
//!
//! [`suite`] reads the suite TOML, [`run`] checks and runs it, [`summary`] aggregates the
//! repetitions and writes summary.md, [`output`] writes the CSV, JSON and plots.

pub mod output;
pub mod run;
pub mod suite;
pub mod summary;

pub use run::{check_suite, run_suite, BenchOptions, BenchResults, RunRecord};
pub use suite::Suite;

/// `rayflow bench`.
pub fn cmd_bench(a: crate::cli::BenchArgs) -> anyhow::Result<()> {
    let mut suite = Suite::load(&a.suite)?;
    if let Some(names) = &a.scenes {
        suite.keep_scenes(names)?;
    }
    if let Some(r) = a.repetitions {
        suite.repetitions = r;
    }
    let opts = BenchOptions {
        progress: !a.quiet,
        skip_invalid: a.skip_invalid,
        reference_dir: a.references.clone(),
        settle_probe: !a.no_settle_probe,
    };
    eprintln!(
        "suite {}: {} scene(s) x {} variant(s) x {} budget(s) x {} repetition(s) = {} runs",
        suite.name,
        suite.scenes.len(),
        suite.variants.len(),
        suite.budgets.len(),
        suite.repetitions,
        suite.run_count()
    );
    if a.dry_run {
        for (scene, variant, ok) in check_suite(&suite)? {
            match ok {
                Ok(()) => println!("runs  {scene} | {variant}"),
                Err(why) => println!("skip  {scene} | {variant}: {why}"),
            }
        }
        return Ok(());
    }
    let out = a
        .out
        .clone()
        .ok_or_else(|| anyhow::anyhow!("--out DIR is required"))?;
    let r = run_suite(&suite, &out, &opts)?;
    let count = |s: &str| r.runs.iter().filter(|x| x.status == s).count();
    println!(
        "{} runs: {} ok, {} skipped, {} failed",
        r.runs.len(),
        count("ok"),
        count("skipped"),
        count("failed")
    );
    for f in ["results.csv", "results.json", "summary.md", "plots/"] {
        println!("wrote {}", out.join(f).display());
    }
    Ok(())
}
