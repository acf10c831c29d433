//! The bounded stress pass (DESIGN §7): every stress scene at small N on the CPU,
//! the GPU column on lavapipe, the path-state bound of big renders, and the CLI.
//!
//! Asserts: no NaN/Inf on the film, no leaks out of closed meshes, no mismatch between
//! backends or against brute force, and that the integer-ULP offset self-intersects less
//! than no offset on the scenes translated to 1e5 and 1e7.

use std::sync::Arc;

use rayflow::scenes::stress::STRESS_SUITE;
use rayflow::stress::rays::OffsetMethod;
use rayflow::stress::{run, StressBackend, StressOptions};

fn small(scenes: &[&str], backend: StressBackend) -> StressOptions {
    StressOptions {
        backend,
        rays: 2000,
        leak_rays: 4000,
        min_grazing: 1e-6,
        brute_rays: 200,
        scenes: scenes.iter().map(|s| s.to_string()).collect(),
        render_size: (24, 24),
        render_spp: 1,
        ..StressOptions::default()
    }
}

#[test]
fn bounded_stress_pass_on_the_cpu() {
    let rep = run(&small(STRESS_SUITE, StressBackend::Cpu)).expect("stress run");
    print!("{}", rayflow::stress::report::table(&rep));
    assert_eq!(rep.scenes.len(), STRESS_SUITE.len());
    assert!(
        rep.failures().is_empty(),
        "must-be-zero checks failed:\n{}",
        rep.failures().join("\n")
    );
    let compared = rayflow::accel::AccelKind::all().len() - 1; // all but brute
    for s in &rep.scenes {
        assert_eq!(s.render.film_nonfinite, 0, "{}", s.spec);
        assert!(s.render.rays > 0, "{}: the render traced nothing", s.spec);
        // Every backend was compared (the reference's own any-vs-closest line included),
        // and brute force saw rays.
        assert_eq!(s.mismatches.len(), compared, "{}", s.spec);
        assert!(s.brute.rays >= 16, "{}", s.spec);
        assert_eq!(s.mismatch_total(), 0, "{}", s.spec);
        assert_eq!(s.leak_total(), 0, "{}", s.spec);
        for m in OffsetMethod::ALL {
            assert_eq!(s.self_hit(m).unwrap().rays, 2000, "{} {m:?}", s.spec);
        }
        assert!(s.gpu.is_err(), "the CPU pass runs no GPU column");
    }
    // Every scene declares closed meshes and got leak rays.
    for s in rep.scenes.iter() {
        assert!(
            s.leak_rays() >= 4000,
            "{}: {} leak rays",
            s.spec,
            s.leak_rays()
        );
    }
    // The integer-ULP offset is why spawned rays do not find their own triangle again: far
    // from the origin, no offset (and a fixed epsilon below the ULP) self-intersects often.
    for spec in ["stress:offset:1e5", "stress:offset:1e7"] {
        let s = rep.scenes.iter().find(|s| s.spec == spec).unwrap();
        let none = s.self_hit(OffsetMethod::None).unwrap().rate();
        let ulp = s.self_hit(OffsetMethod::IntegerUlp).unwrap().rate();
        let eps = s.self_hit(OffsetMethod::Epsilon).unwrap().rate();
        assert!(none > 0.1, "{spec}: no offset self-hits only {none}");
        assert!(ulp < none, "{spec}: int-ULP {ulp} vs none {none}");
        assert!(ulp < eps, "{spec}: int-ULP {ulp} vs eps {eps}");
    }
    // Beside triangles 2e6 across, an offset scaled by the point alone (~1) is far below the
    // intersection error against the huge triangle (it scales with its vertices): the
    // vertex floor of offset_ray_origin_tri is why int-ULP does not self-hit there.
    let s = rep
        .scenes
        .iter()
        .find(|s| s.spec == "stress:huge-tiny")
        .unwrap();
    let point_only = s.self_hit(OffsetMethod::IntegerUlpPoint).unwrap().rate();
    let ulp = s.self_hit(OffsetMethod::IntegerUlp).unwrap().rate();
    assert!(
        point_only > 0.02,
        "huge-tiny: int-ULP |p| self-hits only {point_only}"
    );
    assert!(ulp <= 0.001, "huge-tiny: int-ULP self-hits {ulp}");
}

/// Found by this suite: grazing rays that crossed a face of the closed grid box at
/// 1e-6..1e-5 rad escaped it, with brute force too: the triangle test's old degeneracy guard
/// dropped those thin edge-on crossings (accel/src/triangle.rs, "Edge-on crossings").
#[test]
fn grazing_rays_down_to_1e_6_rad_do_not_leak() {
    let mut opts = small(&["stress:grazing"], StressBackend::Cpu);
    opts.min_grazing = 1e-6;
    opts.leak_rays = 20_000;
    let rep = run(&opts).unwrap();
    assert_eq!(
        rep.scenes[0].leak_total(),
        0,
        "{}",
        rep.failures().join("\n")
    );
}

/// The GPU column on lavapipe (or any Vulkan adapter); with CI=true it must run.
#[test]
fn gpu_column_agrees_with_the_cpu() {
    if rayflow::render_gpu::gpu_context().is_err() {
        assert!(
            std::env::var("CI").is_err(),
            "CI=true but no Vulkan adapter for the GPU column"
        );
        eprintln!("skipping: no Vulkan adapter");
        return;
    }
    let mut opts = small(
        &[
            "stress:room",
            "stress:offset:1e7",
            "stress:zfight:500",
            "stress:closed-mesh",
            "stress:grazing",
        ],
        StressBackend::Gpu,
    );
    opts.rays = 512;
    opts.leak_rays = 1024;
    opts.render_size = (16, 16);
    let rep = run(&opts).expect("stress run on the GPU");
    print!("{}", rayflow::stress::report::table(&rep));
    assert!(
        rep.failures().is_empty(),
        "must-be-zero checks failed:\n{}",
        rep.failures().join("\n")
    );
    for s in &rep.scenes {
        let g = s.gpu.as_ref().unwrap_or_else(|e| panic!("{}: {e}", s.spec));
        assert_eq!(g.rays, 512);
        assert!(g.leak_rays > 0);
        assert_eq!(g.leaks, 0, "{}", s.spec);
        assert_eq!(g.occluded_disagree, 0, "{}", s.spec);
        let r = s.gpu_render.as_ref().expect("a GPU render");
        assert_eq!(r.film_nonfinite, 0, "{}", s.spec);
    }
}

/// A render much larger than the path pool streams work through the pool: the path state
/// is the same size at 2048x2048 as at 128x128 (only the film grows with the image).
#[test]
fn big_renders_stream_through_a_bounded_path_pool() {
    use rayflow::render::{render, Budget, RenderOptions};
    let scene = Arc::new(rayflow::scenes::load_scene("stress:room").unwrap());
    let variant = rayflow::config::Variant::default()
        .with_overrides(&["integrator=\"direct\"".to_string()])
        .unwrap();
    let pool_at = |w: u32| {
        let r = render(
            scene.clone(),
            &variant,
            &RenderOptions {
                width: w,
                height: w,
                budget: Budget::Spp(1),
                progress: false,
                tile: 16,
                part: None,
            },
        )
        .unwrap();
        assert_eq!(r.spp, 1.0);
        assert_eq!(
            r.film.count.iter().filter(|&&c| c == 1).count(),
            (w * w) as usize
        );
        r.pool_bytes
    };
    let small = pool_at(128);
    let big = pool_at(2048);
    let pixels = 2048usize * 2048;
    assert_eq!(small, big, "path state grew with the image");
    // The whole image's path state would take far more than a few bytes per pixel.
    assert!(
        big < pixels * 16,
        "pool {big} bytes for {pixels} pixels: not bounded"
    );
}

#[test]
fn cli_writes_the_report_and_fails_on_bad_scenes() {
    let exe = env!("CARGO_BIN_EXE_rayflow");
    let dir = std::env::temp_dir().join(format!("rayflow-stress-cli-{}", std::process::id()));
    let out = std::process::Command::new(exe)
        .args([
            "stress",
            "--scenes",
            "stress:room,stress:offset:1e5",
            "--rays",
            "300",
        ])
        .args(["--size", "16x16", "--spp", "1", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("stress:offset:1e5") && stdout.contains("self-hit none"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("stress.json")).unwrap()).unwrap();
    assert_eq!(json["scenes"].as_array().unwrap().len(), 2);
    let md = std::fs::read_to_string(dir.join("stress.md")).unwrap();
    assert!(md.contains("| stress:room |") && md.contains("All zero."));
    let _ = std::fs::remove_dir_all(&dir);

    let out = std::process::Command::new(exe)
        .args(["stress", "--scenes", "stress:nope", "--rays", "10"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("stress:nope") && err.contains("unknown stress scene"),
        "{err}"
    );
}

/// The must-be-zero logic itself: a leak, a mismatch or a non-finite film value fails.
#[test]
fn failures_name_what_is_not_zero() {
    let opts = small(&["stress:room"], StressBackend::Cpu);
    let mut rep = run(&StressOptions {
        rays: 64,
        leak_rays: 64,
        ..opts
    })
    .unwrap();
    assert!(rep.failures().is_empty());
    let s = &mut rep.scenes[0];
    s.leaks[0].escaped = 2;
    s.mismatches[1].closest = 1;
    s.render.film_nonfinite = 3;
    let f = rep.failures();
    assert_eq!(f.len(), 3, "{f:?}");
    assert!(
        f.iter().any(|m| m.contains("leaked out of 'sphere'")),
        "{f:?}"
    );
    assert!(f.iter().any(|m| m.contains("bvh2-hq disagrees")), "{f:?}");
    assert!(
        f.iter().any(|m| m.contains("3 non-finite film values")),
        "{f:?}"
    );
}
