//! The bench's clock warm-up before each timed GPU run (src/render_gpu/clock_warmup.rs):
//! an armed run warms once, at its first timed loop (a hybrid render's cache build, not
//! again at its render), and an unarmed render never does. In a binary of its own: the arm
//! is process-wide, and a render in a parallel test would take it.

mod common;
mod gpu_common;

use rayflow::render_gpu::{arm_clock_warmup, clock_warmups_taken, disarm_clock_warmup};

#[test]
fn an_armed_gpu_run_warms_the_clocks_once() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    if std::env::var("RAYFLOW_GPU_WARM_CLOCKS").is_ok() {
        eprintln!("RAYFLOW_GPU_WARM_CLOCKS is set: the counts below would differ; skipped");
        return;
    }
    let o = common::spp_options(16, 16, 2);
    for (what, set) in [
        ("path", &["backend=gpu"][..]),
        ("hybrid", &["integrator=hybrid", "backend=gpu"][..]),
        (
            "direct+cache",
            &["integrator=direct+cache", "backend=gpu"][..],
        ),
    ] {
        let v = common::variant(set);
        let before = clock_warmups_taken();
        let scene = common::scene_arc("cornell");
        let render = |scene| match what {
            "hybrid" => rayflow::render_hybrid::render_hybrid(scene, &v, &o).map(|h| h.report),
            "direct+cache" => rayflow::render_cache::render_with_cache(scene, &v, &o).map(|r| r.0),
            _ => rayflow::render::render(scene, &v, &o),
        };
        render(scene.clone()).expect("unarmed render");
        assert_eq!(
            clock_warmups_taken(),
            before,
            "{what}: an unarmed render warmed"
        );
        arm_clock_warmup();
        render(scene).expect("armed render");
        disarm_clock_warmup();
        assert_eq!(
            clock_warmups_taken(),
            before + 1,
            "{what}: an armed run warms once"
        );
    }
}
