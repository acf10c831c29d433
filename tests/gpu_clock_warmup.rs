//! The bench's clock warm-up before each timed GPU run (src/render_gpu/clock_warmup.rs):
//! an armed run warms once, at its first timed loop (a hybrid render's cache build, not
//! again at its render), and an unarmed render never does; with the warm-up set to
//! `never` an armed run does not warm, with `always` an unarmed render does. In a binary of
//! its own, one test: the arm and the installed setup are process-wide, and a render in a
//! parallel test would take the arm.

mod common;
mod gpu_common;

use rayflow::render_gpu::{arm_clock_warmup, clock_warmups_taken, disarm_clock_warmup};
use rayflow::setup::{ClockWarmup, Setup, WarmClocksWhen};

fn install_warm_clocks(when: WarmClocksWhen) {
    rayflow::setup::install(Setup {
        warm_clocks: ClockWarmup {
            when,
            ..ClockWarmup::default()
        },
        ..Setup::default()
    });
}

#[test]
fn an_armed_gpu_run_warms_the_clocks_once() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    install_warm_clocks(WarmClocksWhen::Armed);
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
        let render = |scene| rayflow::render::render(scene, &v, &o);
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

    // `never`: an armed run does not warm either.
    install_warm_clocks(WarmClocksWhen::Never);
    let v = common::variant(&["backend=gpu"]);
    let scene = common::scene_arc("cornell");
    let before = clock_warmups_taken();
    arm_clock_warmup();
    rayflow::render::render(scene.clone(), &v, &o).expect("armed render, never warm");
    disarm_clock_warmup();
    assert_eq!(clock_warmups_taken(), before, "never: an armed run warmed");

    // `always`: every timed loop warms, unarmed single renders too (a path render has one).
    install_warm_clocks(WarmClocksWhen::Always);
    rayflow::render::render(scene.clone(), &v, &o).expect("unarmed render, always warm");
    assert_eq!(
        clock_warmups_taken(),
        before + 1,
        "always: an unarmed path render warms once"
    );
    rayflow::render::render(scene, &v, &o).expect("second unarmed render, always warm");
    assert_eq!(
        clock_warmups_taken(),
        before + 2,
        "always: every render warms"
    );
    install_warm_clocks(WarmClocksWhen::Armed);
}
