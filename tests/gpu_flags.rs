//! The command line's GPU flags reach the render: `--gpus 2` on one adapter needs
//! `--gpu-logical-devices` (without it the error names the flag), `--gpu-timestamps` turns
//! the per-stage times on, and `--log rayflow::gpu::batches=debug` prints each batch's wall
//! time (nothing without it).

mod gpu_common;

use std::process::Output;

/// `rayflow render cornell --backend gpu --size 16x16 --spp 2 ARGS`: (output, stdout, stderr).
fn render_gpu(tag: &str, args: &[&str]) -> (Output, String, String) {
    let args = [&["--backend", "gpu"][..], args].concat();
    gpu_common::render_cli(&format!("gpu-flags-{tag}"), "cornell", 2, &args)
}

/// Whether this machine has two adapters for `--gpus 2` (then no logical device is needed).
fn two_adapters() -> bool {
    use rayflow::pipeline::gpu::{AdapterPolicy, ContextOptions, GpuContext};
    GpuContext::open_many(AdapterPolicy::Any, Some(2), &ContextOptions::default()).is_ok()
}

#[test]
fn two_gpus_on_one_adapter_need_logical_devices() {
    if gpu_common::context().is_none() || two_adapters() {
        return;
    }
    let (out, _, err) = render_gpu("gpus2", &["--gpus", "2"]);
    assert_eq!(out.status.code(), Some(1), "exit code");
    assert!(
        err.contains("2 GPUs asked for") && err.contains("--gpu-logical-devices"),
        "the error names the flag: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let (out, stdout, err) = render_gpu("gpus2-logical", &["--gpus", "2", "--gpu-logical-devices"]);
    assert!(out.status.success(), "exit code {:?}", out.status);
    assert!(err.contains("on 2 GPUs"), "two devices: {err}");
    assert!(stdout.contains("backend gpu"), "stdout: {stdout}");
}

#[test]
fn the_batch_log_and_timestamps_follow_their_flags() {
    let Some(ctx) = gpu_common::context() else {
        return;
    };
    let (out, _, err) = render_gpu("plain", &[]);
    assert!(out.status.success(), "exit code {:?}", out.status);
    assert!(!err.contains("gpu batch 0:"), "no batch log unasked: {err}");
    assert!(err.contains("per-stage GPU times: off"), "{err}");

    let (out, _, err) = render_gpu(
        "logged",
        &["--log", "rayflow::gpu::batches=debug", "--gpu-timestamps"],
    );
    assert!(out.status.success(), "exit code {:?}", out.status);
    assert!(
        err.lines().any(|l| l.starts_with("gpu batch 0: ")),
        "a bare batch-log line: {err}"
    );
    if ctx.has_timestamps() {
        assert!(err.contains("; GPU time "), "per-stage times: {err}");
    }

    let (out, _, err) = render_gpu("badlog", &["--log", "rayflow=loud"]);
    assert_eq!(out.status.code(), Some(1), "exit code");
    assert!(err.contains("--log 'rayflow=loud'"), "{err}");
}
