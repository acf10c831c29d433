//! GPU failures are messages, never panics: a missing adapter, a scene or a slot buffer over
//! the adapter's limits (forced small with `--gpu-max-binding` / `--gpu-max-buffer`, which
//! lower the limits the device is requested with), a lost device. Through the CLI (exit
//! code and message) where its flags decide, in process for the lost device.
//! `backend = "auto"` takes the CPU when the GPU cannot take the render, and says so.

mod gpu_common;

use std::process::Output;
use std::sync::Arc;

use rayflow::config::Variant;
use rayflow::pipeline::gpu::{AdapterPolicy, GpuContext};
use rayflow::render::{Budget, RenderOptions};

/// `rayflow render SCENE --size 16x16 --spp 1 ARGS`: (output, stdout, stderr).
fn render_cli(scene: &str, args: &[&str]) -> (Output, String, String) {
    gpu_common::render_cli("gpu-errors", scene, 1, args)
}

fn no_panic(stderr: &str) {
    assert!(
        !stderr.contains("panicked"),
        "a panic instead of an error: {stderr}"
    );
}

/// The adapter the GPU tests run on (lavapipe in CI), to name it with `--gpu-adapter`.
fn adapter_name() -> Option<String> {
    gpu_common::context().map(|c| c.info.name.clone())
}

#[test]
fn backend_gpu_without_an_adapter_exits_1_with_a_message() {
    let (out, _, err) = render_cli(
        "cornell",
        &["--backend", "gpu", "--gpu-adapter", "no-such-adapter-xyz"],
    );
    no_panic(&err);
    assert_eq!(out.status.code(), Some(1), "exit code");
    assert!(
        err.contains("no Vulkan adapter whose name contains 'no-such-adapter-xyz'"),
        "message: {err}"
    );
}

#[test]
fn backend_auto_without_an_adapter_takes_the_cpu_and_says_so() {
    let (out, stdout, err) = render_cli(
        "cornell",
        &["--backend", "auto", "--gpu-adapter", "no-such-adapter-xyz"],
    );
    no_panic(&err);
    assert!(out.status.success(), "exit code {:?}", out.status);
    assert!(
        err.contains("backend auto: no hardware GPU adapter, using the CPU"),
        "message: {err}"
    );
    assert!(stdout.contains("backend cpu"), "stdout: {stdout}");
}

#[test]
fn backend_auto_takes_the_gpu_only_when_it_says_so() {
    // Lavapipe (CI) is no hardware GPU: auto takes the CPU. On a machine with a GPU it
    // takes the GPU. Either way the report and the message agree.
    let (out, stdout, err) = render_cli("cornell", &["--backend", "auto"]);
    no_panic(&err);
    assert!(out.status.success(), "exit code {:?}", out.status);
    let said_gpu = err.contains("backend auto: using the GPU");
    let said_cpu = err.contains("using the CPU");
    assert!(said_gpu != said_cpu, "auto must say which it took: {err}");
    assert_eq!(stdout.contains("backend gpu"), said_gpu, "stdout: {stdout}");
}

#[test]
fn scene_over_the_bindings_is_refused_naming_the_table_and_the_limits() {
    let Some(ctx) = gpu_common::context() else {
        return;
    };
    let name = ctx.info.name.clone();
    // 4 KiB per binding: the teapot's 16,282 triangles (1.5 MiB) take 382 pages, more
    // storage buffers than the adapter has. Refused after the scene is read, before its
    // accel is built.
    let limits = ["--gpu-adapter", name.as_str(), "--gpu-max-binding", "4096"];
    let (out, _, err) = render_cli(
        "cornell-teapot",
        &[&["--backend", "gpu"], &limits[..]].concat(),
    );
    no_panic(&err);
    assert_eq!(out.status.code(), Some(1), "exit code");
    let max = ctx.limits.max_storage_buffers_per_shader_stage;
    assert!(
        err.contains("cannot fit the GPU: table 'triangles' needs at least 1.5 MiB (16282 elements of 96 bytes)")
            && err.contains("pages of the adapter's storage binding of 4 KiB (max_storage_buffer_binding_size)")
            && err.contains(&format!("more than the adapter's max_storage_buffers_per_shader_stage = {max}")),
        "message: {err}"
    );

    // auto: the same render on the CPU, with the reason.
    let (out, stdout, err) = render_cli(
        "cornell-teapot",
        &[&["--backend", "auto"], &limits[..]].concat(),
    );
    no_panic(&err);
    assert!(out.status.success(), "exit code {:?}", out.status);
    assert!(
        err.contains("backend auto: the GPU cannot take this render")
            && err.contains("max_storage_buffers_per_shader_stage")
            && err.contains("using the CPU"),
        "message: {err}"
    );
    assert!(stdout.contains("backend cpu"), "stdout: {stdout}");
}

#[test]
fn an_impossible_scene_fails_within_a_second_before_it_is_generated() {
    let Some(ctx) = gpu_common::context() else {
        return;
    };
    let name = ctx.info.name.clone();
    // 100 M triangles in 1 MiB bindings: 9.6 GB of scene triangles in 12,208 pages. The
    // scene would take minutes and 10 GB to generate; its size is known from its name.
    let t = std::time::Instant::now();
    let (out, _, err) = render_cli(
        "stress:big:100000000",
        &[
            "--backend",
            "gpu",
            "--gpu-adapter",
            name.as_str(),
            "--gpu-max-binding",
            "1048576",
        ],
    );
    let seconds = t.elapsed().as_secs_f64();
    no_panic(&err);
    assert_eq!(out.status.code(), Some(1), "exit code");
    let max = ctx.limits.max_storage_buffers_per_shader_stage;
    assert!(
        err.contains("scene 'stress:big:100000000' cannot fit the GPU: table 'triangles' needs at least 8.9 GiB (99999924 elements of 96 bytes), 12208 pages of the adapter's storage binding of 1 MiB")
            && err.contains(&format!("more than the adapter's max_storage_buffers_per_shader_stage = {max}")),
        "message: {err}"
    );
    assert!(seconds < 1.0, "the refusal took {seconds:.2} s");
}

#[test]
fn slot_buffer_over_the_binding_limit_is_refused_naming_the_column() {
    let Some(name) = adapter_name() else { return };
    // The Cornell box fits in 64 KiB bindings; a pool of 65536 paths does not (one vec4
    // column of it is 1 MiB).
    let limits = [
        "--gpu-adapter",
        name.as_str(),
        "--gpu-max-binding",
        "65536",
        "--set",
        "pool.gpu_paths=65536",
    ];
    let (out, _, err) = render_cli("cornell", &[&["--backend", "gpu"], &limits[..]].concat());
    no_panic(&err);
    assert_eq!(out.status.code(), Some(1), "exit code");
    assert!(
        err.contains("a pool of 65536 paths")
            && err.contains("column ")
            && err.contains("max_storage_buffer_binding_size of 65536 bytes"),
        "message: {err}"
    );
    let (out, stdout, err) = render_cli("cornell", &[&["--backend", "auto"], &limits[..]].concat());
    no_panic(&err);
    assert!(out.status.success(), "exit code {:?}", out.status);
    assert!(
        err.contains("the GPU cannot take this render") && err.contains("using the CPU"),
        "message: {err}"
    );
    assert!(stdout.contains("backend cpu"), "stdout: {stdout}");
}

#[test]
fn buffer_over_max_buffer_size_is_refused() {
    let Some(name) = adapter_name() else { return };
    let args = [
        "--backend",
        "gpu",
        "--gpu-adapter",
        name.as_str(),
        "--gpu-max-buffer",
        "8192",
    ];
    let (out, _, err) = render_cli("cornell-teapot", &args);
    no_panic(&err);
    assert_eq!(out.status.code(), Some(1), "exit code");
    // Lowering max_buffer_size lowers the binding limit with it: the pages are 8 KiB.
    assert!(
        err.contains(
            "pages of the adapter's storage binding of 8 KiB (max_storage_buffer_binding_size)"
        ),
        "message: {err}"
    );
}

#[test]
fn lost_device_is_an_error_not_a_panic() {
    if gpu_common::context().is_none() {
        return;
    }
    // A device of its own, destroyed before the render: every later use of it fails.
    let ctx = match GpuContext::new(AdapterPolicy::Any) {
        Ok(Some(c)) => Arc::new(c),
        other => panic!("a second device on the test adapter: {:?}", other.err()),
    };
    ctx.device.destroy();
    let scene = Arc::new(rayflow::scenes::builtin("cornell").unwrap().unwrap());
    let opts = RenderOptions {
        width: 16,
        height: 16,
        budget: Budget::Spp(1),
        progress: false,
        tile: 16,
        part: None,
    };
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        gpu_common::render_on(
            ctx.clone(),
            scene,
            &Variant::default(),
            &opts,
            &Default::default(),
        )
    }));
    let r = r.expect("the render panicked on a lost device");
    let e = match r {
        Ok(_) => panic!("a render on a destroyed device succeeded"),
        Err(e) => format!("{e:#}"),
    };
    eprintln!("lost device: {e}");
    assert!(
        e.starts_with("the GPU device was lost"),
        "unclear message: {e}"
    );
}
