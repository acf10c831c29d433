//! The study's table: one row per backend (or GPU configuration) and ray kind, written as
//! Markdown, CSV and JSON.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// Accel backend (`bvh2`, `kdtree`, …).
    pub backend: String,
    /// `cpu`, or `gpu` (then `config` names layout/scheme/distribution).
    pub device: String,
    pub config: String,
    pub ray_kind: String,
    pub rays: usize,
    pub mrays_per_s: f64,
    /// CPU: this row's rays/s divided by the fastest CPU backend's for the same ray kind.
    pub ratio_to_fastest: f64,
    pub build_ms: f64,
    pub bytes: u64,
    pub nodes: usize,
    pub leaves: usize,
    pub sah_cost: f64,
    pub depth: u32,
    /// Node visits per ray (CPU counted pass; GPU rows: not measured, NaN → null).
    pub steps_per_ray: Option<f64>,
    pub tests_per_ray: Option<f64>,
    /// Rays disagreeing with brute force (on the subsample) or with the first backend's CPU
    /// answers (on all rays).
    pub mismatches: usize,
    pub mismatches_vs_brute: usize,
    pub brute_sample: usize,
    pub mismatches_vs_first: usize,
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.1}")).unwrap_or_else(|| "–".into())
}

pub fn markdown(rows: &[Row], first_backend: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| backend | device | config | rays | kind | Mrays/s | × fastest | build ms | MiB | nodes | leaves | SAH | depth | steps/ray | tests/ray | mismatches (brute / first) |"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"
    );
    for r in rows {
        let ratio = if r.device == "cpu" {
            format!("{:.2}", r.ratio_to_fastest)
        } else {
            "–".into()
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.2} | {} | {:.1} | {:.2} | {} | {} | {:.1} | {} | {} | {} | {} (brute {}/{}, {first_backend} {}/{}) |",
            r.backend,
            r.device,
            r.config,
            r.rays,
            r.ray_kind,
            r.mrays_per_s,
            ratio,
            r.build_ms,
            r.bytes as f64 / (1024.0 * 1024.0),
            r.nodes,
            r.leaves,
            r.sah_cost,
            r.depth,
            fmt_opt(r.steps_per_ray),
            fmt_opt(r.tests_per_ray),
            r.mismatches,
            r.mismatches_vs_brute,
            r.brute_sample,
            r.mismatches_vs_first,
            r.rays,
        );
    }
    s
}

pub fn write_csv(path: &Path, rows: &[Row]) -> Result<()> {
    let mut s = String::from(
        "backend,device,config,ray_kind,rays,mrays_per_s,ratio_to_fastest,build_ms,bytes,nodes,leaves,sah_cost,depth,steps_per_ray,tests_per_ray,mismatches,mismatches_vs_brute,brute_sample,mismatches_vs_first\n",
    );
    let o = |x: Option<f64>| x.map(|v| format!("{v:.3}")).unwrap_or_default();
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.4},{:.4},{:.3},{},{},{},{:.3},{},{},{},{},{},{},{}",
            r.backend,
            r.device,
            r.config,
            r.ray_kind,
            r.rays,
            r.mrays_per_s,
            r.ratio_to_fastest,
            r.build_ms,
            r.bytes,
            r.nodes,
            r.leaves,
            r.sah_cost,
            r.depth,
            o(r.steps_per_ray),
            o(r.tests_per_ray),
            r.mismatches,
            r.mismatches_vs_brute,
            r.brute_sample,
            r.mismatches_vs_first
        );
    }
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

/// `study.json`: an array of rows.
pub fn write_json(path: &Path, rows: &[Row]) -> Result<()> {
    std::fs::write(path, serde_json::to_string_pretty(rows)?)
        .with_context(|| format!("writing {}", path.display()))
}
