//! Aggregation over repetitions and the Markdown summary: per scene, which variant reaches
//! each error level first, and its speed-up over the baseline (plain `path`).
//!
//! Time to reach a level: each variant's points (mean wall time, mean error over the
//! repetitions of one budget) are sorted by time; the level is reached between the first
//! two consecutive points that bracket it, at the time interpolated linearly in log-log
//! space. If the variant's fastest point is already below the level, the time is reported as
//! an upper bound (`≤ t`); if no point reaches it, as not reached.

use std::fmt::Write as _;

use super::run::{BenchResults, RunRecord};

/// Mean and spread over the repetitions of one (scene, variant, budget).
#[derive(Clone, Debug)]
pub struct Point {
    pub budget: String,
    pub n: usize,
    pub seconds: f64,
    pub spp: f64,
    pub mrays_per_s: f64,
    pub error: f64,
    pub error_sd: f64,
    pub error_min: f64,
    pub error_max: f64,
}

/// The points of one variant on one scene, in time order.
#[derive(Clone, Debug)]
pub struct Curve {
    pub variant: String,
    pub points: Vec<Point>,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// Scene labels in suite order.
pub fn scenes(r: &BenchResults) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for run in &r.runs {
        if !out.contains(&run.scene) {
            out.push(run.scene.clone());
        }
    }
    out
}

/// Variant names in suite order.
pub fn variants(r: &BenchResults) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for run in &r.runs {
        if !out.contains(&run.variant) {
            out.push(run.variant.clone());
        }
    }
    out
}

/// `16spp` or `0.5s`, the label of a run's budget.
pub fn budget_label(run: &RunRecord) -> String {
    if run.budget_kind == "spp" {
        format!("{}spp", run.budget)
    } else {
        format!("{}s", run.budget)
    }
}

/// The curves of every variant with at least one successful run on `scene`.
pub fn curves(r: &BenchResults, scene: &str) -> Vec<Curve> {
    let mut out = Vec::new();
    for v in variants(r) {
        let ok: Vec<&RunRecord> = r
            .runs
            .iter()
            .filter(|x| x.scene == scene && x.variant == v && x.status == "ok")
            .collect();
        let mut budgets: Vec<String> = Vec::new();
        for x in &ok {
            let b = budget_label(x);
            if !budgets.contains(&b) {
                budgets.push(b);
            }
        }
        let mut points = Vec::new();
        for b in budgets {
            let reps: Vec<&&RunRecord> = ok.iter().filter(|x| budget_label(x) == b).collect();
            let errs: Vec<f64> = reps.iter().filter_map(|x| x.metric(&r.metric)).collect();
            let secs: Vec<f64> = reps.iter().filter_map(|x| x.seconds).collect();
            if errs.is_empty() || secs.is_empty() {
                continue;
            }
            points.push(Point {
                budget: b,
                n: errs.len(),
                seconds: mean(&secs),
                spp: mean(&reps.iter().filter_map(|x| x.spp).collect::<Vec<_>>()),
                mrays_per_s: mean(
                    &reps
                        .iter()
                        .filter_map(|x| x.mrays_per_s)
                        .collect::<Vec<_>>(),
                ),
                error: mean(&errs),
                error_sd: sd(&errs),
                error_min: errs.iter().cloned().fold(f64::INFINITY, f64::min),
                error_max: errs.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            });
        }
        points.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
        if !points.is_empty() {
            out.push(Curve { variant: v, points });
        }
    }
    out
}

/// When a curve first reaches `level`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reach {
    /// Interpolated time.
    At(f64),
    /// Already below the level at its fastest point, which took this long.
    AtMost(f64),
    NotReached,
}

impl Reach {
    pub fn time(&self) -> Option<f64> {
        match self {
            Reach::At(t) | Reach::AtMost(t) => Some(*t),
            Reach::NotReached => None,
        }
    }
    fn text(&self) -> String {
        match self {
            Reach::At(t) => secs(*t),
            Reach::AtMost(t) => format!("≤ {}", secs(*t)),
            Reach::NotReached => "not reached".into(),
        }
    }
}

/// Time for `c` to reach error `level` (see the module docs).
pub fn time_to_reach(c: &Curve, level: f64) -> Reach {
    let p = &c.points;
    if p.is_empty() {
        return Reach::NotReached;
    }
    if p[0].error <= level {
        return Reach::AtMost(p[0].seconds);
    }
    for w in p.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a.error > level && b.error <= level {
            let (la, lb) = (a.error.ln(), b.error.ln());
            let f = (level.ln() - la) / (lb - la);
            let t = (a.seconds.ln() + f * (b.seconds.ln() - a.seconds.ln())).exp();
            return Reach::At(t);
        }
    }
    Reach::NotReached
}

/// The error levels of a scene: the suite's, or the baseline's mean errors at its budgets.
pub fn levels(r: &BenchResults, curves: &[Curve]) -> Vec<f64> {
    if let Some(l) = &r.error_levels {
        return l.clone();
    }
    // The baseline's fastest point is left out when there are others: every variant at
    // least as good there only gets an upper bound (`≤ t`), which ranks nothing.
    let mut l: Vec<f64> = curves
        .iter()
        .find(|c| c.variant == r.baseline)
        .map(|c| {
            let skip = usize::from(c.points.len() > 1);
            c.points.iter().skip(skip).map(|p| p.error).collect()
        })
        .unwrap_or_default();
    l.sort_by(|a, b| b.total_cmp(a));
    l.dedup();
    l
}

fn secs(t: f64) -> String {
    if t >= 10.0 {
        format!("{t:.1} s")
    } else if t >= 0.1 {
        format!("{t:.2} s")
    } else {
        format!("{:.1} ms", t * 1e3)
    }
}

/// summary.md.
pub fn markdown(r: &BenchResults) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Benchmark summary: {}\n", r.suite);
    let ok = r.runs.iter().filter(|x| x.status == "ok").count();
    let skipped = r.runs.iter().filter(|x| x.status == "skipped").count();
    let failed = r.runs.iter().filter(|x| x.status == "failed").count();
    let _ = writeln!(
        s,
        "Suite `{}`: {} runs ({ok} ok, {skipped} skipped, {failed} failed), {} repetition(s) each, error metric **{}** against each scene's reference, baseline variant `{}`. \
         Times are wall seconds of the render (accel build and any `warmup` renders excluded), means over repetitions; errors are means over repetitions (± one standard deviation). \
         CPU figures come from one shared machine: compare variants within this run, not across runs.\n",
        r.suite_file,
        r.runs.len(),
        r.repetitions,
        r.metric,
        r.baseline
    );
    for scene in scenes(r) {
        let cs = curves(r, &scene);
        let _ = writeln!(s, "## {scene}\n");
        if let Some(rf) = r.references.iter().find(|x| x.scene == scene) {
            let _ = writeln!(
                s,
                "Reference: `{}`, {}x{}, {}{}.\n",
                rf.path,
                rf.width,
                rf.height,
                rf.spp.map(|n| format!("{n} spp")).unwrap_or_else(|| "external".into()),
                rf.rel_mse_estimate
                    .map(|e| format!(
                        ", its own noise estimate relMSE ≈ {e:.2e} (errors below a few times this are limited by the reference)"
                    ))
                    .unwrap_or_default()
            );
        }
        let lv = levels(r, &cs);
        let base = cs.iter().find(|c| c.variant == r.baseline);
        if !lv.is_empty() {
            let _ = writeln!(
                s,
                "| {} level | first to reach it | its time | `{}` time | speed-up over `{}` |",
                r.metric, r.baseline, r.baseline
            );
            let _ = writeln!(s, "|---:|---|---:|---:|---:|");
            for &l in &lv {
                let mut best: Option<(&Curve, Reach)> = None;
                for c in &cs {
                    let t = time_to_reach(c, l);
                    if let Some(tt) = t.time() {
                        if best.is_none_or(|(_, b)| tt < b.time().unwrap_or(f64::INFINITY)) {
                            best = Some((c, t));
                        }
                    }
                }
                let bt = base
                    .map(|b| time_to_reach(b, l))
                    .unwrap_or(Reach::NotReached);
                match best {
                    Some((c, t)) => {
                        let speedup = match (bt, t) {
                            (Reach::NotReached, _) => {
                                let tmax = base
                                    .and_then(|b| b.points.last())
                                    .map(|p| p.seconds)
                                    .unwrap_or(f64::NAN);
                                format!(
                                    "> {:.2}× (`{}` did not reach it in {})",
                                    tmax / t.time().unwrap(),
                                    r.baseline,
                                    secs(tmax)
                                )
                            }
                            (Reach::At(a), Reach::At(b)) => format!("{:.2}×", a / b),
                            (a, b) => {
                                format!("≈ {:.2}× (bounds)", a.time().unwrap() / b.time().unwrap())
                            }
                        };
                        let _ = writeln!(
                            s,
                            "| {l:.3e} | `{}` | {} | {} | {speedup} |",
                            c.variant,
                            t.text(),
                            bt.text()
                        );
                    }
                    None => {
                        let _ = writeln!(s, "| {l:.3e} | none | — | {} | — |", bt.text());
                    }
                }
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(
            s,
            "| variant | budget | spp | time | Mrays/s | {} (± sd) |",
            r.metric
        );
        let _ = writeln!(s, "|---|---|---:|---:|---:|---:|");
        for c in &cs {
            for p in &c.points {
                let _ = writeln!(
                    s,
                    "| `{}` | {} | {:.1} | {} | {:.2} | {:.3e} ± {:.1e} |",
                    c.variant,
                    p.budget,
                    p.spp,
                    secs(p.seconds),
                    p.mrays_per_s,
                    p.error,
                    p.error_sd
                );
            }
        }
        let _ = writeln!(
            s,
            "\nPlots: `plots/{scene}_error_vs_time.svg` (.png), `plots/{scene}_stages.svg` (.png); images and heatmaps in `images/{scene}/`.\n"
        );
    }
    let not_ok: Vec<&RunRecord> = r.runs.iter().filter(|x| x.status != "ok").collect();
    if !not_ok.is_empty() {
        let _ = writeln!(s, "## Runs not run or failed\n");
        let mut seen: Vec<(String, String, String)> = Vec::new();
        for x in not_ok {
            let key = (
                x.scene.clone(),
                x.variant.clone(),
                x.reason.clone().unwrap_or_default(),
            );
            if !seen.contains(&key) {
                let _ = writeln!(
                    s,
                    "- {} `{}` on {}: {}",
                    x.status,
                    x.variant,
                    x.scene,
                    key.2.replace('\n', " ")
                );
                seen.push(key);
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(pts: &[(f64, f64)]) -> Curve {
        Curve {
            variant: "v".into(),
            points: pts
                .iter()
                .map(|&(t, e)| Point {
                    budget: String::new(),
                    n: 1,
                    seconds: t,
                    spp: 0.0,
                    mrays_per_s: 0.0,
                    error: e,
                    error_sd: 0.0,
                    error_min: e,
                    error_max: e,
                })
                .collect(),
        }
    }

    #[test]
    fn reach_interpolates_in_log_log() {
        // error ∝ 1/t: from (1 s, 1e-2) to (4 s, 2.5e-3); 5e-3 is reached at 2 s.
        let c = curve(&[(1.0, 1e-2), (4.0, 2.5e-3)]);
        match time_to_reach(&c, 5e-3) {
            Reach::At(t) => assert!((t - 2.0).abs() < 1e-9, "{t}"),
            other => panic!("{other:?}"),
        }
        assert_eq!(time_to_reach(&c, 2e-2), Reach::AtMost(1.0));
        assert_eq!(time_to_reach(&c, 1e-3), Reach::NotReached);
    }
}
