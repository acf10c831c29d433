//! The stress report as a text table (stdout) and Markdown; JSON is the serde form of
//! [`StressReport`].

use std::fmt::Write;

use super::rays::{OffsetMethod, FIXED_EPSILON};
use super::{SceneResult, StressReport};

fn si(n: u64) -> String {
    match n {
        n if n >= 10_000_000 => format!("{:.0}M", n as f64 / 1e6),
        n if n >= 1_000_000 => format!("{:.1}M", n as f64 / 1e6),
        n if n >= 10_000 => format!("{:.0}k", n as f64 / 1e3),
        n => n.to_string(),
    }
}

fn percent(r: Option<&super::checks::SelfHits>) -> String {
    match r {
        Some(s) if s.self_hits == 0 => "0".into(),
        Some(s) => format!("{:.3}%", 100.0 * s.rate()),
        None => "-".into(),
    }
}

fn gpu_cell(r: &SceneResult) -> String {
    match &r.gpu {
        Ok(g) => format!(
            "prim {} val {} any {} leak {}/{}",
            g.prim_disagree,
            g.value_disagree,
            g.occluded_disagree,
            g.leaks,
            si(g.leak_rays as u64)
        ),
        Err(why) => why.clone(),
    }
}

fn cells(r: &SceneResult) -> Vec<String> {
    let nan = match &r.gpu_render {
        Some(g) => format!(
            "{}→{} (gpu {}→{})",
            r.render.bad_samples, r.render.film_nonfinite, g.bad_samples, g.film_nonfinite
        ),
        None => format!("{}→{}", r.render.bad_samples, r.render.film_nonfinite),
    };
    let leaks = if r.leaks.is_empty() {
        "no closed mesh".to_string()
    } else {
        format!("{}/{}", r.leak_total(), si(r.leak_rays() as u64))
    };
    let compared = r.mismatches.len() - 1; // less the reference's own any-vs-closest line
    vec![
        r.spec.clone(),
        si(r.triangles as u64),
        si(r.rays_traced),
        nan,
        percent(r.self_hit(OffsetMethod::None)),
        percent(r.self_hit(OffsetMethod::Epsilon)),
        percent(r.self_hit(OffsetMethod::IntegerUlpPoint)),
        percent(r.self_hit(OffsetMethod::IntegerUlp)),
        leaks,
        format!(
            "{} ({} backends × {}, brute {})",
            r.mismatch_total(),
            compared,
            si(r.mixed_rays as u64),
            r.brute.rays
        ),
        gpu_cell(r),
    ]
}

const HEADER: [&str; 11] = [
    "scene",
    "tris",
    "rays",
    "NaN/Inf made→film",
    "self-hit none",
    "eps 1e-4",
    "int-ULP |p|",
    "int-ULP",
    "leaks",
    "mismatches",
    "cpu vs gpu",
];

/// One line per scene, as it finishes.
pub fn row_line(r: &SceneResult) -> String {
    let c = cells(r);
    format!(
        "{}: {} tris, {} rays, NaN/Inf {}, self-hits none {} eps {} ulp|p| {} ulp {}, leaks {}, mismatches {}, {} ({:.1} s)",
        c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], r.seconds
    )
}

/// The fixed-width table printed to stdout.
pub fn table(rep: &StressReport) -> String {
    let rows: Vec<Vec<String>> = rep.scenes.iter().map(cells).collect();
    let mut width: Vec<usize> = HEADER.iter().map(|h| h.chars().count()).collect();
    for r in &rows {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let mut s = String::new();
    let line = |s: &mut String, cells: &[String]| {
        for (k, (c, w)) in cells.iter().zip(&width).enumerate() {
            let pad = w - c.chars().count();
            if k > 0 {
                s.push_str("  ");
            }
            s.push_str(c);
            s.push_str(&" ".repeat(pad));
        }
        s.push('\n');
    };
    line(&mut s, &HEADER.map(String::from));
    for r in &rows {
        line(&mut s, r);
    }
    s.push_str(&notes(rep));
    s
}

fn notes(rep: &StressReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\nper scene: {} mixed rays through every backend (closest and any hit, bit-exact against \
         the reference), the first 'brute N' of them through brute force; {} spawned rays per offset \
         method (none: the surface point; eps: moved {FIXED_EPSILON} scene units along the normal; \
         int-ULP |p|: offset_ray_origin, 256 ULPs of the point; int-ULP: offset_ray_origin_tri, also at          least 32 ULPs of the triangle's largest vertex coordinate); {} rays from inside the closed meshes (grazing ones down to {:.0e} rad); a {}x{} render at {} spp \
         (NaN/Inf samples made → non-finite values reaching the film). {:.1} s in all.",
        rep.rays, rep.rays, rep.leak_rays, rep.min_grazing, rep.render_size.0, rep.render_size.1, rep.render_spp, rep.seconds
    );
    for r in &rep.scenes {
        let _ = writeln!(
            s,
            "{}: scene {:.2} s, {} build {:.2} s ({:.2} Mrays/s closest+any), render {:.1} Mrays/s \
             ({} build {:.2} s), peak RSS {}",
            r.spec,
            r.scene_seconds,
            r.reference,
            r.reference_build_seconds,
            r.reference_mrays_per_s,
            r.render.mrays_per_s,
            r.reference,
            r.render.accel_build_seconds,
            r.peak_rss_bytes
                .map_or("?".into(), |b| format!("{:.0} MiB", b as f64 / 1048576.0))
        );
    }
    s
}

/// The Markdown report (stress.md).
pub fn markdown(rep: &StressReport) -> String {
    let mut s = String::from("# rayflow stress\n\n");
    let _ = writeln!(s, "| {} |", HEADER.join(" | "));
    let _ = writeln!(s, "|{}", "---|".repeat(HEADER.len()));
    for r in &rep.scenes {
        let _ = writeln!(s, "| {} |", cells(r).join(" | "));
    }
    s.push('\n');
    for line in notes(rep).lines().filter(|l| !l.is_empty()) {
        let _ = writeln!(s, "- {line}");
    }
    s.push_str("\n## Scenes\n\n");
    for r in &rep.scenes {
        let _ = writeln!(s, "- `{}`: {}", r.spec, r.about);
        for m in &r.mismatches {
            let _ = writeln!(
                s,
                "  - {}: {} closest / {} any-hit mismatches of {} rays (built in {:.2} s, traced in {:.2} s)",
                m.backend, m.closest, m.occluded, m.rays, m.build_seconds, m.trace_seconds
            );
        }
        for l in &r.leaks {
            let _ = writeln!(
                s,
                "  - leaks '{}': {} escaped ({} also with brute force; {} of {} grazing rays), {} not occluded, of {} rays",
                l.mesh, l.escaped, l.brute_escaped, l.grazing_escaped, l.grazing_rays, l.unoccluded, l.rays
            );
            for e in &l.examples {
                let _ = writeln!(
                    s,
                    "    - ray {:?}: hit prim {} (object {:?}) at t {}, brute prim {} at t {}",
                    e.ray, e.prim, e.object, e.t, e.brute_prim, e.brute_t
                );
            }
        }
        if let Ok(g) = &r.gpu {
            let _ = writeln!(
                s,
                "  - GPU {} ({}): {:.1} Mrays/s, max relative t difference {:.2e}",
                g.adapter, g.config, g.mrays_per_s, g.max_rel_t
            );
        }
    }
    let failures = rep.failures();
    s.push_str("\n## Must-be-zero checks\n\n");
    if failures.is_empty() {
        s.push_str("All zero.\n");
    } else {
        for f in failures {
            let _ = writeln!(s, "- FAIL {f}");
        }
    }
    s
}
