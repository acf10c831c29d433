//! Adaptive path tracing on the GPU: the tile statistics computed on the device
//! (gi/src/adaptive/convergence.wgsl) against the CPU's `tile_error` on the same film, and
//! a whole GPU adaptive render against the CPU one for the same seed.

mod common;
mod gpu_common;

use std::mem::{offset_of, size_of};
use std::sync::Arc;

use common::render_adaptive;
use rayflow::config::{Backend, Variant};
use rayflow::gi::adaptive::{
    pass_batches, tile_error, tile_job, Criterion, PixelSums, SchedulerSettings, TileJob,
    TileScheduler, TileStatsParams, TILE_STATS_WGSL,
};
use rayflow::kernels::gpu::tile_stats::GpuTileStats;
use rayflow::pipeline::gpu::wgpu::naga;
use rayflow::pipeline::gpu::{validate_wgsl, GpuOptions, ShaderLibrary};
use rayflow::render::{Budget, RenderOptions};
use rayflow::render_gpu::GpuSession;

#[test]
fn tile_stats_structs_match_naga_layout() {
    let composed = ShaderLibrary::new()
        .compose_source("convergence.wgsl", TILE_STATS_WGSL, &[])
        .unwrap();
    let module = validate_wgsl(&composed).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let check = |name: &str, size: usize, fields: &[(&str, usize)]| {
        let (h, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no struct {name}"));
        assert_eq!(layouter[h].size as usize, size, "{name} size");
        let naga::TypeInner::Struct { members, .. } = &ty.inner else {
            panic!("{name} is not a struct")
        };
        assert_eq!(members.len(), fields.len(), "{name} members");
        for (m, (f, off)) in members.iter().zip(fields) {
            assert_eq!(m.name.as_deref(), Some(*f), "{name} member order");
            assert_eq!(m.offset as usize, *off, "{name}.{f} offset");
        }
    };
    check(
        "TileStatsParams",
        size_of::<TileStatsParams>(),
        &[
            ("width", offset_of!(TileStatsParams, width)),
            ("odd_base", offset_of!(TileStatsParams, odd_base)),
            ("even_base", offset_of!(TileStatsParams, even_base)),
            ("tiles", offset_of!(TileStatsParams, tiles)),
            ("criterion", offset_of!(TileStatsParams, criterion)),
            ("_pad0", offset_of!(TileStatsParams, _pad0)),
            ("_pad1", offset_of!(TileStatsParams, _pad1)),
            ("_pad2", offset_of!(TileStatsParams, _pad2)),
        ],
    );
    check(
        "TileJob",
        size_of::<TileJob>(),
        &[
            ("x0", offset_of!(TileJob, x0)),
            ("y0", offset_of!(TileJob, y0)),
            ("w", offset_of!(TileJob, w)),
            ("h", offset_of!(TileJob, h)),
            ("samples", offset_of!(TileJob, samples)),
            ("_pad0", offset_of!(TileJob, _pad0)),
            ("_pad1", offset_of!(TileJob, _pad1)),
            ("_pad2", offset_of!(TileJob, _pad2)),
        ],
    );
}

/// One pass of 5 samples per pixel over every tile of a 40x24 cornell render (tiles of 16:
/// edge tiles 8 wide), traced by the GPU session; then the tile errors of the film on the
/// GPU and, from the same film read back, on the CPU, for both criteria. Also a pass
/// claimed with one sample (+inf: fewer than two samples never converge).
#[test]
fn gpu_tile_statistics_equal_cpu_tile_error() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let v = Variant {
        seed: 21,
        ..Variant::default()
    };
    let (w, h) = (40, 24);
    let res = rayflow::cpu_session::scene_resources(scene, &v, w, h).unwrap();
    let mut session = GpuSession::from_resources(
        ctx.clone(),
        (&res.0, res.1),
        &v,
        &GpuOptions::default(),
        None,
        None,
    )
    .unwrap();
    let settings = SchedulerSettings {
        tmax: 100,
        rays_per_pixel: 5,
        ..SchedulerSettings::default()
    };
    let sched = TileScheduler::new(w, h, settings.clone());
    let mut s2 = TileScheduler::new(w, h, settings);
    let pass = s2.next_pass().unwrap();
    assert_eq!(pass.tiles.len(), sched.tiles.len());
    for (items, samples, period) in pass_batches(&sched, &pass, session.pool) {
        session.run_items(&items, &samples, period).unwrap();
    }
    session.exec.finish().unwrap();
    let film = session.film().unwrap();
    let stats = GpuTileStats::new(ctx, sched.tiles.len()).unwrap();
    for crit in [Criterion::OddEvenMax, Criterion::Normalised] {
        let jobs: Vec<TileJob> = pass
            .tiles
            .iter()
            .map(|&(t, k)| tile_job(&sched, t, k))
            .collect();
        let gpu = stats
            .compute(&session.exec, session.graph.size.0, &jobs, crit)
            .unwrap();
        let cpu: Vec<f32> = pass
            .tiles
            .iter()
            .map(|&(t, k)| {
                tile_error(
                    crit,
                    sched.tiles[t].pixels.iter().map(|&p| {
                        let (o, e) = (film.sum_odd[p as usize], film.sum_even[p as usize]);
                        PixelSums {
                            sum_odd: [o.x, o.y, o.z],
                            sum_even: [e.x, e.y, e.z],
                            samples: k,
                        }
                    }),
                )
            })
            .collect();
        eprintln!("{crit:?}: gpu {gpu:?}\n  cpu {cpu:?}");
        assert!(
            cpu.iter().any(|&e| e > 1e-3),
            "a noisy film: some tile error is large"
        );
        for (i, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
            let tol = 1e-5 * c.abs().max(1e-3);
            assert!(
                (g - c).abs() <= tol,
                "{crit:?} tile {i}: gpu {g} cpu {c} (tolerance {tol})"
            );
        }
        let one: Vec<TileJob> = jobs.iter().map(|j| TileJob { samples: 1, ..*j }).collect();
        let inf = stats
            .compute(&session.exec, session.graph.size.0, &one, crit)
            .unwrap();
        assert!(inf.iter().all(|e| e.is_infinite()), "{inf:?}");
    }
}

fn adaptive_variant(backend: Backend, criterion: &str) -> Variant {
    let mut v = Variant::default()
        .with_overrides(&[
            "seed=17".into(),
            "adaptive.enabled=true".into(),
            "adaptive.tmax=4".into(),
            "adaptive.rays_per_pixel=2".into(),
            "adaptive.min_passes=2".into(),
            "adaptive.epsilon=0.05".into(),
            format!("adaptive.criterion=\"{criterion}\""),
        ])
        .unwrap();
    v.backend = backend;
    v
}

/// The GPU adaptive render against the CPU one (same seed, same scheduler settings): the
/// sample maps must agree tile for tile. They could only part where a tile's error lies
/// within float rounding of epsilon on one backend and not the other (the GPU and CPU path
/// arithmetic differ in the last bits); the test allows no such tile and reports how close
/// the errors come. TMAX 4 of 20 tiles: tiles wait, enter, leave, and the rays per pixel
/// double at the end.
#[test]
fn gpu_adaptive_sample_map_equals_cpu() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let o = RenderOptions {
        width: 80,
        height: 64,
        budget: Budget::Spp(64),
        progress: false,
        tile: 16,
        part: None,
    };
    for crit in ["odd-even", "normalised"] {
        let cpu =
            render_adaptive(scene.clone(), &adaptive_variant(Backend::Cpu, crit), &o).unwrap();
        let gpu =
            render_adaptive(scene.clone(), &adaptive_variant(Backend::Gpu, crit), &o).unwrap();
        assert_eq!(gpu.report.backend, "gpu");
        eprintln!(
            "{crit}: cpu {} passes, {} converged, {} capped; gpu {} passes, {} converged, {} capped",
            cpu.passes, cpu.converged, cpu.capped, gpu.passes, gpu.converged, gpu.capped
        );
        let (min, max) = gpu_common::assert_same_sample_maps(crit, &cpu, &gpu);
        eprintln!("{crit}: spp {min}..{max}");
        assert_eq!(cpu.report.film.count, gpu.report.film.count);
    }
}

/// The GPU adaptive driver under a time budget far too short for its tiles (TMAX 4 of 20):
/// progressive rounds give every tile its minimum passes first, as on the CPU.
#[test]
fn gpu_time_budget_gives_every_tile_its_minimum_passes() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let o = RenderOptions {
        width: 80,
        height: 64,
        budget: Budget::Seconds(1e-4),
        progress: false,
        tile: 16,
        part: None,
    };
    let r = render_adaptive(scene, &adaptive_variant(Backend::Gpu, "odd-even"), &o).unwrap();
    assert_eq!(r.report.backend, "gpu");
    common::assert_first_round_only(&r, 4);
}
