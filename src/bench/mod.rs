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
        only_run: a.run,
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
    if a.jobs {
        let mut flags = Vec::new();
        if let Some(s) = &a.scenes {
            flags.push(format!("--scenes {}", s.join(",")));
        }
        if let Some(r) = a.repetitions {
            flags.push(format!("--repetitions {r}"));
        }
        if let Some(r) = &a.references {
            flags.push(format!("--references {}", r.display()));
        }
        if a.skip_invalid {
            flags.push("--skip-invalid".into());
        }
        for line in run::job_lines(&suite, &out, &flags) {
            println!("{line}");
        }
        return Ok(());
    }
    if let Some(i) = a.run {
        let r = run_suite(&suite, &out, &opts)?;
        let rec = &r.runs[0];
        println!(
            "run {i}: {} | {} | {} {} rep {}: {}{}",
            rec.scene,
            rec.variant,
            rec.budget_kind,
            rec.budget,
            rec.rep,
            rec.status,
            rec.reason
                .as_deref()
                .map(|r| format!(" ({r})"))
                .unwrap_or_default()
        );
        return Ok(());
    }
    let r = match a.collect {
        true => run::collect(&suite, &out, &opts)?,
        false => run_suite(&suite, &out, &opts)?,
    };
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
