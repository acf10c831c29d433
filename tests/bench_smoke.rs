//! The smoke suite end to end (benches/suites/smoke.toml, as CI runs it) and the suite's
//! error handling: a bad override fails before anything runs, naming the key and the line;
//! an unknown integrator can be skipped with its reason in the summary; references are
//! cached and reused.

use std::path::{Path, PathBuf};

use rayflow::bench::{run_suite, BenchOptions, BenchResults, RunRecord, Suite};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rayflow_bench_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn suite_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/suites/smoke.toml")
}

fn mean_error(r: &BenchResults, scene: &str, variant: &str, spp: f64) -> f64 {
    let v: Vec<f64> = r
        .runs
        .iter()
        .filter(|x| {
            x.scene == scene && x.variant == variant && x.budget_kind == "spp" && x.budget == spp
        })
        .map(|x| x.rel_mse.expect("rel_mse of an ok run"))
        .collect();
    assert!(!v.is_empty(), "no runs for {scene} {variant} {spp}");
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn smoke_suite_runs_end_to_end_with_consistent_outputs() {
    let suite = Suite::load(&suite_path()).unwrap();
    let out = tmp_dir("smoke");
    let r = run_suite(&suite, &out, &BenchOptions::default()).unwrap();

    // One row per scene × variant × budget × repetition, all of them run.
    let expected = suite.scenes.len()
        * suite.variants.len()
        * suite.budgets.len()
        * suite.repetitions as usize;
    assert_eq!(r.runs.len(), expected);
    let bad: Vec<&RunRecord> = r.runs.iter().filter(|x| x.status != "ok").collect();
    assert!(
        bad.is_empty(),
        "runs not ok: {:?}",
        bad.iter()
            .map(|x| (&x.variant, &x.reason))
            .collect::<Vec<_>>()
    );
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        expected + 1,
        "results.csv: header + one line per run"
    );
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for line in csv.lines().skip(1) {
        // no field of the smoke suite needs quoting, so commas count the cells
        assert_eq!(line.split(',').count(), header.len(), "{line}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(json["runs"].as_array().unwrap().len(), expected);
    // Integrators without a cache: an explicit null, not a zero; direct+cache: its figures.
    for (x, j) in r.runs.iter().zip(json["runs"].as_array().unwrap()) {
        if x.integrator.as_deref() == Some("direct+cache") {
            assert!(x.cache_records.unwrap() > 0 && x.cache_build_seconds.unwrap() > 0.0);
            assert!(x.cache_build_seconds.unwrap() <= x.seconds.unwrap() + 1e-9);
        } else {
            assert!(
                j["cache_records"].is_null() && j["cache_build_seconds"].is_null(),
                "{j}"
            );
        }
    }
    assert!(
        r.runs.iter().any(|x| x.cache_records.is_some()),
        "the suite has a cached variant"
    );

    for x in &r.runs {
        let secs = x.seconds.unwrap();
        assert!(
            x.rays_traced.unwrap() > 0 && x.mrays_per_s.unwrap() > 0.0,
            "{x:?}"
        );
        if x.budget_kind == "spp" {
            assert_eq!(x.spp.unwrap(), x.budget, "spp budget honoured");
        } else {
            // a time budget stops at the first batch boundary past it
            // (a cache build longer than the budget leaves no time for samples)
            let cache_s = x.cache_build_seconds.unwrap_or(0.0);
            assert!(
                secs >= x.budget && (x.spp.unwrap() > 0.0 || cache_s >= x.budget),
                "{x:?}"
            );
        }
        let stage_sum: f64 = x.stage_seconds.iter().map(|s| s.seconds).sum();
        assert!(
            (stage_sum > 0.0 || x.spp == Some(0.0)) && stage_sum <= secs * 1.05 + 1e-3,
            "stage times {stage_sum} within the wall time {secs}"
        );
        assert!(x.pool_bytes.unwrap() > 0 && x.accel_bytes.unwrap() > 0);
    }

    // Errors fall with the budget for path (fixed seeds; 1/spp would be ×4 per step).
    for scene in ["cornell", "cornell-teapot"] {
        let e1 = mean_error(&r, scene, "path", 1.0);
        let e4 = mean_error(&r, scene, "path", 4.0);
        let e16 = mean_error(&r, scene, "path", 16.0);
        assert!(
            e4 < e1 / 2.0 && e16 < e4 / 2.5,
            "{scene} path relMSE {e1:.3e} {e4:.3e} {e16:.3e}"
        );
        // direct misses indirect light: its error stalls far above path's at 16 spp.
        let d16 = mean_error(&r, scene, "direct", 16.0);
        let d4 = mean_error(&r, scene, "direct", 4.0);
        assert!(
            d16 > 3.0 * e16 && d16 > 0.7 * d4,
            "{scene} direct {d4:.3e} -> {d16:.3e} vs path {e16:.3e}"
        );
    }

    // The recorded metrics are those of the saved image against the reference.
    let refs: Vec<(String, rayflow::image_io::RgbImage)> = r
        .references
        .iter()
        .map(|f| {
            (
                f.scene.clone(),
                rayflow::image_io::read_exr(Path::new(&f.path)).unwrap(),
            )
        })
        .collect();
    for x in r.runs.iter().filter(|x| x.rep == 0) {
        let png = out.join(x.image.as_ref().unwrap());
        let heat = out.join(x.heatmap.as_ref().unwrap());
        assert!(
            png.exists() && heat.exists(),
            "{} / {}",
            png.display(),
            heat.display()
        );
        let exr = PathBuf::from(png.display().to_string().replace(".png", ".exr"));
        let img = rayflow::image_io::read_exr(&exr).unwrap();
        let reference = &refs.iter().find(|(s, _)| *s == x.scene).unwrap().1;
        let m = rayflow::metrics::compare(&img, reference).unwrap();
        assert_eq!(m.rel_mse, x.rel_mse.unwrap(), "{}", exr.display());
        assert_eq!(m.flip, x.flip.unwrap());
    }
    for f in &r.references {
        assert_eq!(f.spp, Some(1024));
        assert!(f.rel_mse_estimate.unwrap() < 2e-3, "{f:?}");
    }

    // Plots and summary.
    for scene in ["cornell", "cornell-teapot"] {
        for kind in ["error_vs_time", "stages"] {
            for ext in ["svg", "png"] {
                let p = out.join(format!("plots/{scene}_{kind}.{ext}"));
                assert!(
                    std::fs::metadata(&p)
                        .map(|m| m.len() > 1000)
                        .unwrap_or(false),
                    "{}",
                    p.display()
                );
            }
        }
    }
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(md.contains("## cornell\n") && md.contains("## cornell-teapot\n"));
    assert!(
        md.contains("speed-up over `path`") && md.contains("first to reach it"),
        "{md}"
    );
    // path's own 16-spp error is one of the levels, and someone reaches it.
    assert!(!md.contains("| none |"), "{md}");
    std::fs::remove_dir_all(&out).ok();
}

const MINI: &str = r#"
[suite]
name = "mini"
repetitions = 1

[[scene]]
name = "cornell"
size = [12, 12]
reference_spp = 16

[[variant]]
name = "path"

[[variant]]
name = "odd"
set = ["shadow.rays=2"]

[budgets]
spp = [1]
"#;

fn write_suite(dir: &Path, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join("suite.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_override_fails_before_anything_runs_naming_key_and_line() {
    let dir = tmp_dir("badkey");
    let p = write_suite(&dir, &MINI.replace("shadow.rays=2", "shadow.rayz=2"));
    let out = dir.join("out");
    let suite = Suite::load(&p).unwrap();
    let e = format!(
        "{:#}",
        run_suite(&suite, &out, &BenchOptions::default()).unwrap_err()
    );
    assert!(
        e.contains("shadow.rayz") && e.contains("suite.toml:16:"),
        "{e}"
    );
    assert!(e.contains("nothing was run"), "{e}");
    assert!(
        !out.exists(),
        "nothing may be written before the suite is valid"
    );

    // A value of the wrong type names the key too.
    let p = write_suite(
        &dir,
        &MINI.replace("shadow.rays=2", "shadow.rays=\\\"many\\\""),
    );
    let e = format!(
        "{:#}",
        run_suite(&Suite::load(&p).unwrap(), &out, &BenchOptions::default()).unwrap_err()
    );
    assert!(e.contains("'shadow.rays'"), "{e}");
    assert!(!out.exists());

    // Malformed suite TOML: file:line and the key.
    let p = write_suite(
        &dir,
        &MINI.replace("reference_spp = 16", "reference_sp = 16"),
    );
    let e = format!("{:#}", Suite::load(&p).unwrap_err());
    assert!(
        e.contains("suite.toml:9:") && e.contains("reference_sp"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unknown_integrator_is_skipped_with_reason_and_references_are_reused() {
    let dir = tmp_dir("skip");
    let text = MINI
        .replace("shadow.rays=2", "integrator=no-such-integrator")
        .replace("repetitions = 1", "repetitions = 1\nskip_invalid = true");
    let p = write_suite(&dir, &text);
    let suite = Suite::load(&p).unwrap();
    let out = dir.join("out");
    let r = run_suite(&suite, &out, &BenchOptions::default()).unwrap();
    assert_eq!(r.runs.len(), 2);
    let skipped = r.runs.iter().find(|x| x.variant == "odd").unwrap();
    assert_eq!(skipped.status, "skipped");
    let why = skipped.reason.as_deref().unwrap();
    assert!(
        why.contains("integrator") && why.contains("no-such-integrator"),
        "{why}"
    );
    assert!(skipped.rel_mse.is_none() && skipped.seconds.is_none());
    assert_eq!(
        r.runs.iter().find(|x| x.variant == "path").unwrap().status,
        "ok"
    );
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("skipped `odd` on cornell") && md.contains("no-such-integrator"),
        "{md}"
    );
    assert!(r.references[0].rendered_now);

    // Same reference folder: the cached reference is reused, not rendered again.
    let opts = BenchOptions {
        reference_dir: Some(out.join("references")),
        ..BenchOptions::default()
    };
    let again = run_suite(&suite, &dir.join("out2"), &opts).unwrap();
    assert!(!again.references[0].rendered_now);
    assert_eq!(again.references[0].spp, Some(16));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn scene_filter_keeps_the_named_scenes_and_names_an_unknown_one() {
    let paper = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("benches/suites/paper.toml");
    let mut suite = Suite::load(&paper).unwrap();
    let all = suite.run_count();
    suite.keep_scenes(&["dragon".into()]).unwrap();
    assert_eq!(suite.scenes.len(), 1);
    assert_eq!(suite.scenes[0].label, "dragon");
    assert_eq!(suite.run_count() * 3, all);
    let e = format!(
        "{:#}",
        suite.keep_scenes(&["conference".into()]).unwrap_err()
    );
    assert!(
        e.contains("paper.toml") && e.contains("'conference'") && e.contains("dragon"),
        "{e}"
    );
}

/// `warmup = N` renders each run's variant N times off the clock first; the timed run's
/// image is the one without warm-ups (the same seed), so its error is too.
#[test]
fn warm_up_renders_leave_the_timed_runs_images_unchanged() {
    let dir = tmp_dir("warmup");
    let plain = write_suite(&dir.join("plain"), MINI);
    let warm = write_suite(
        &dir.join("warm"),
        &MINI.replace("name = \"mini\"", "name = \"mini\"\nwarmup = 2"),
    );
    let s_warm = Suite::load(&warm).unwrap();
    assert_eq!(s_warm.warmup, Some(2));
    assert_eq!(Suite::load(&plain).unwrap().warmup, None);
    let opts = BenchOptions {
        reference_dir: Some(dir.join("refs")),
        ..BenchOptions::default()
    };
    let a = run_suite(&Suite::load(&plain).unwrap(), &dir.join("out_plain"), &opts).unwrap();
    let b = run_suite(&s_warm, &dir.join("out_warm"), &opts).unwrap();
    assert_eq!(a.runs.len(), b.runs.len());
    for (x, y) in a.runs.iter().zip(&b.runs) {
        assert_eq!(x.status, "ok");
        assert_eq!((x.variant.as_str(), x.spp), (y.variant.as_str(), y.spp));
        assert_eq!(
            x.rel_mse, y.rel_mse,
            "{}: the warm-ups changed the image",
            x.variant
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The suite as jobs (`--jobs`, `--run I`, `--collect`): each job runs one run into the
/// shared folder, and the collected results are the one-process suite's, run for run (the
/// same rows and images, so the same errors); a missing record names its run.
#[test]
fn the_suite_as_jobs_collects_to_the_one_process_results() {
    let dir = tmp_dir("jobs");
    let p = write_suite(&dir, MINI);
    let suite = Suite::load(&p).unwrap();
    let whole = run_suite(&suite, &dir.join("whole"), &BenchOptions::default()).unwrap();
    let out = dir.join("jobs");
    let lines = rayflow::bench::run::job_lines(&suite, &out, &[]);
    assert_eq!(lines.len(), whole.runs.len());
    assert!(lines[1].ends_with("--run 1 --quiet"), "{}", lines[1]);
    let opts = |i: Option<usize>| BenchOptions {
        reference_dir: Some(dir.join("whole/references")),
        only_run: i,
        ..BenchOptions::default()
    };
    // The last job alone first: its record is there, the others are missing.
    run_suite(&suite, &out, &opts(Some(1))).unwrap();
    let e = format!(
        "{:#}",
        rayflow::bench::run::collect(&suite, &out, &opts(None)).unwrap_err()
    );
    assert!(e.contains("runs 0 are missing"), "{e}");
    run_suite(&suite, &out, &opts(Some(0))).unwrap();
    let e = format!("{:#}", run_suite(&suite, &out, &opts(Some(2))).unwrap_err());
    assert!(e.contains("--run 2") && e.contains("2 runs"), "{e}");
    let jobs = rayflow::bench::run::collect(&suite, &out, &opts(None)).unwrap();
    assert_eq!(jobs.runs.len(), whole.runs.len());
    for (a, b) in whole.runs.iter().zip(&jobs.runs) {
        assert_eq!(
            (&a.scene, &a.variant, a.budget, a.rep, &a.status),
            (&b.scene, &b.variant, b.budget, b.rep, &b.status)
        );
        assert_eq!(
            a.rel_mse, b.rel_mse,
            "{} {}: the same image",
            a.scene, a.variant
        );
    }
    for f in ["results.csv", "results.json", "summary.md"] {
        assert!(out.join(f).exists(), "{f} collected");
    }
    std::fs::remove_dir_all(&dir).ok();
}
