//! The one render dispatch (`render::render_outcome`): every integrator, plain and
//! adaptive, renders through it on the CPU and reports what its driver made (the cache, the
//! tiles); the combinations without a driver are errors that name their keys, from the
//! library and from the CLI, before anything is built.

mod common;

use rayflow::render::{check_combination, render_outcome, RenderOutcome};

fn outcome(sets: &[&str]) -> RenderOutcome {
    let v = common::variant(sets);
    render_outcome(
        common::scene_arc("cornell"),
        &v,
        &common::spp_options(16, 16, 4),
    )
    .unwrap_or_else(|e| panic!("{sets:?}: {e:#}"))
}

fn refused(sets: &[&str]) -> String {
    let v = common::variant(sets);
    let e = check_combination(&v).expect_err(&format!("{sets:?} has no driver"));
    let again = render_outcome(
        common::scene_arc("cornell"),
        &v,
        &common::spp_options(8, 8, 1),
    )
    .err()
    .map(|e| format!("{e:#}"));
    let e = format!("{e:#}");
    assert_eq!(
        again.as_deref(),
        Some(e.as_str()),
        "the render refuses the same way"
    );
    e
}

const ADAPTIVE: &str = "adaptive.enabled=true";
const QUICK_CACHE: [&str; 2] = ["cache.sectors_theta=4", "cache.sectors_phi=12"];

#[test]
fn every_integrator_renders_plain_and_adaptive_through_the_one_dispatch() {
    for integrator in ["path", "direct", "direct+cache", "hybrid"] {
        for adaptive in [false, true] {
            if integrator == "direct+cache" && adaptive {
                continue; // refused: see below
            }
            let mut sets = vec![
                "backend=\"cpu\"".to_string(),
                format!("integrator=\"{integrator}\""),
            ];
            sets.extend(QUICK_CACHE.iter().map(|s| s.to_string()));
            if adaptive {
                sets.push(ADAPTIVE.into());
            }
            let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
            let o = outcome(&sets);
            let what = format!("{integrator}, adaptive {adaptive}");
            let has_cache = matches!(integrator, "direct+cache" | "hybrid");
            assert_eq!(
                o.cache.is_some(),
                has_cache,
                "{what}: the cache is reported"
            );
            if let Some(c) = &o.cache {
                assert!(!c.built.cache.records.is_empty(), "{what}: records");
                assert!(c.seconds > 0.0 && c.seconds <= o.report.elapsed.as_secs_f64());
            }
            assert_eq!(
                o.adaptive.is_some(),
                adaptive,
                "{what}: the adaptive report"
            );
            let img = o.report.film.image();
            assert!(
                img.data
                    .iter()
                    .all(|p| p.iter().all(|c| c.is_finite() && *c >= 0.0)),
                "{what}: finite image"
            );
            let mean: f32 =
                img.data.iter().map(|p| p[0] + p[1] + p[2]).sum::<f32>() / img.data.len() as f32;
            assert!(mean > 0.05, "{what}: the box is lit (mean {mean})");
            if !adaptive {
                assert!(o.report.film.count.iter().all(|&c| c == 4), "{what}: 4 spp");
            }
        }
    }
}

#[test]
fn combinations_without_a_driver_are_errors_naming_their_keys() {
    let e = refused(&["integrator=\"direct+cache\"", ADAPTIVE]);
    assert!(
        e.contains("'integrator'") && e.contains("'adaptive.enabled'"),
        "{e}"
    );
    let e = refused(&["backend=\"cpu\"", "gpus=\"2\""]);
    assert!(e.contains("'gpus'") && e.contains("'backend'"), "{e}");
    // The adaptive cached render is the hybrid's; a cached render spreads over several GPUs.
    check_combination(&common::variant(&["integrator=\"hybrid\"", ADAPTIVE])).unwrap();
    check_combination(&common::variant(&[
        "integrator=\"direct+cache\"",
        "backend=\"gpu\"",
        "gpus=\"2\"",
    ]))
    .unwrap();
}
