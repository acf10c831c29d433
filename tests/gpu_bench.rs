//! `rayflow bench` on the GPU backend: one shared context for the whole suite, settled
//! between runs (a tiny submission that lets wgpu free the finished run's buffers,
//! `render_gpu::settle_shared_gpu_context`). The settling must not change any image: two
//! passes over the same suite give the same errors, run for run, on lavapipe.

mod gpu_common;

use std::path::PathBuf;

use rayflow::bench::{run_suite, BenchOptions, Suite};

const SUITE: &str = r#"
[suite]
name = "gpu-mini"
backend = "gpu"
repetitions = 1

[[scene]]
name = "cornell-teapot"
size = [16, 12]
reference_spp = 16

[[variant]]
name = "path"

[[variant]]
name = "hybrid"
set = ["integrator=hybrid", "cache.sectors_theta=4", "cache.sectors_phi=12"]

[[variant]]
name = "path again"

[budgets]
spp = [2]
"#;

#[test]
fn a_gpu_suite_settles_between_runs_without_changing_an_image() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    let dir = std::env::temp_dir().join(format!("rayflow-gpu-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path: PathBuf = dir.join("suite.toml");
    std::fs::write(&path, SUITE).unwrap();
    let suite = Suite::load(&path).unwrap();
    let opts = BenchOptions {
        reference_dir: Some(dir.join("refs")),
        ..BenchOptions::default()
    };
    let a = run_suite(&suite, &dir.join("a"), &opts).unwrap();
    let b = run_suite(&suite, &dir.join("b"), &opts).unwrap();
    assert_eq!(a.runs.len(), 3);
    for (x, y) in a.runs.iter().zip(&b.runs) {
        assert_eq!(x.status, "ok", "{}: {:?}", x.variant, x.reason);
        assert_eq!(x.backend.as_deref(), Some("gpu"), "{}", x.variant);
        assert_eq!(
            x.rel_mse, y.rel_mse,
            "{}: another image the second time",
            x.variant
        );
    }
    // The same variant before and after a cache build renders the same image.
    assert_eq!(a.runs[0].rel_mse, a.runs[2].rel_mse);
    assert!(
        a.runs[1].cache_records.unwrap_or(0) > 0,
        "hybrid built no cache"
    );
    std::fs::remove_dir_all(&dir).ok();
}
