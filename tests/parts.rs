//! A render in parts (`--part K/N`) and their merge (`rayflow merge`): the parts of a render
//! add up to the one-process film bit for bit, for 1, 2, 3 and 7 parts of `path`,
//! `direct+cache` and `hybrid` on the CPU and of `path` and `hybrid` on the GPU (lavapipe
//! here); through the CLI the merged EXR is the one-process EXR byte for byte; parts of
//! different renders, a missing part and a part given twice are errors naming the file,
//! exit 1, with no output written; adaptive and timed renders do not split; sample ranges
//! (`--samples A..B`) merge to the one-process render within float rounding.

mod common;
mod gpu_common;

use std::path::{Path, PathBuf};
use std::process::Command;

use rayflow::render::{render_outcome, Budget, Part, RenderOptions, RenderReport};

/// Gathers of 4x12 sectors: a quick irradiance cache.
const QUICK_CACHE: [&str; 2] = ["cache.sectors_theta=4", "cache.sectors_phi=12"];

fn options(part: Option<Part>) -> RenderOptions {
    RenderOptions {
        part,
        ..common::spp_options(40, 24, 4)
    }
}

fn render(sets: &[&str], part: Option<Part>) -> RenderReport {
    let v = common::variant(sets);
    render_outcome(common::scene_arc("cornell"), &v, &options(part))
        .unwrap_or_else(|e| panic!("{sets:?} part {part:?}: {e:#}"))
        .report
}

/// The films of `n` parts added, against the whole render's film, bit for bit; each part
/// traced some pixels and no pixel is in two parts.
fn assert_parts_make_the_whole(what: &str, sets: &[&str], n: u32) {
    let whole = render(sets, None);
    let mut sum = render(sets, Some(Part { index: 0, count: n }));
    for k in 1..n {
        let part = render(sets, Some(Part { index: k, count: n }));
        let traced = part.film.count.iter().filter(|&&c| c > 0).count();
        assert!(traced > 0, "{what}: part {k}/{n} traced no pixel");
        let overlap = (0..part.film.count.len())
            .filter(|&i| part.film.count[i] > 0 && sum.film.count[i] > 0)
            .count();
        assert_eq!(
            overlap, 0,
            "{what}: part {k}/{n} overlaps the parts before it"
        );
        sum.film.add(&part.film);
    }
    gpu_common::assert_same_film_bits(&format!("{what}, {n} parts"), &whole, &sum);
}

#[test]
fn cpu_parts_add_up_to_the_whole_render_bit_for_bit() {
    for n in [1, 2, 3, 7] {
        assert_parts_make_the_whole("path", &["backend=\"cpu\"", "seed=11"], n);
    }
    let cached = |integrator: &str| {
        let mut sets = vec![
            "backend=\"cpu\"".to_string(),
            format!("integrator=\"{integrator}\""),
        ];
        sets.extend(QUICK_CACHE.iter().map(|s| s.to_string()));
        sets
    };
    for integrator in ["direct+cache", "hybrid"] {
        let sets = cached(integrator);
        let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
        // Each part builds the same cache (from the whole image's G-buffer), so its pixels
        // take the same samples as in the whole render.
        for n in [2, 3] {
            assert_parts_make_the_whole(integrator, &sets, n);
        }
    }
}

#[test]
fn gpu_parts_add_up_to_the_whole_render_bit_for_bit() {
    let Some(_ctx) = gpu_or_skip!() else { return };
    assert_parts_make_the_whole("gpu path", &["backend=\"gpu\"", "seed=13"], 3);
    let mut sets = vec![
        "backend=\"gpu\"",
        "integrator=\"hybrid\"",
        "cache.path_from=2",
    ];
    sets.extend(QUICK_CACHE);
    // With the hand-off to path tracing's graph from sample 2 on.
    assert_parts_make_the_whole("gpu hybrid", &sets, 2);
}

#[test]
fn adaptive_and_timed_renders_do_not_split() {
    let part = Some(Part { index: 0, count: 2 });
    let v = common::variant(&["backend=\"cpu\"", "adaptive.enabled=true"]);
    let e = render_outcome(common::scene_arc("cornell"), &v, &options(part)).err();
    let e = format!("{:#}", e.expect("an adaptive render in parts"));
    assert!(e.contains("--part 0/2") && e.contains("adaptive"), "{e}");
    let timed = RenderOptions {
        budget: Budget::Seconds(0.1),
        ..options(part)
    };
    let v = common::variant(&["backend=\"cpu\""]);
    let e = render_outcome(common::scene_arc("cornell"), &v, &timed).err();
    let e = format!("{:#}", e.expect("a timed render in parts"));
    assert!(e.contains("--spp"), "{e}");
    for bad in ["2/2", "1", "a/3", "-1/3"] {
        assert!(bad.parse::<Part>().is_err(), "--part {bad} parsed");
    }
}

fn rayflow(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rayflow"))
        .args(args)
        .output()
        .expect("running rayflow");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    if !out.status.success() {
        assert_eq!(out.status.code(), Some(1), "exit code; stderr: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    (out.status.success(), stderr)
}

fn render_cli(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let exr = dir.join(name);
    let mut args = vec![
        "render",
        "cornell",
        "--backend",
        "cpu",
        "--size",
        "40x24",
        "--spp",
        "4",
        "--quiet",
        "--exr",
    ];
    let exr_s = exr.to_string_lossy().into_owned();
    args.push(&exr_s);
    args.extend_from_slice(extra);
    let (ok, err) = rayflow(&args);
    assert!(ok, "rayflow {args:?}: {err}");
    exr
}

/// `rayflow merge LIST -o bad` fails (exit 1), its error contains `names`, and `bad` is
/// not written.
fn assert_merge_refused(what: &str, list: &[&PathBuf], bad: &Path, names: &str) {
    let mut args = vec!["merge".to_string()];
    args.extend(list.iter().map(|p| p.to_string_lossy().into_owned()));
    args.extend(["-o".to_string(), bad.to_string_lossy().into_owned()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, err) = rayflow(&args);
    assert!(!ok, "{what}: merged");
    assert!(err.contains(names), "{what}: the error names it: {err}");
    assert!(!bad.exists(), "{what}: an output was written");
}

#[test]
fn the_cli_merges_parts_into_the_one_process_exr_and_refuses_parts_of_other_renders() {
    let dir = std::env::temp_dir().join(format!("rayflow-parts-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let whole = render_cli(&dir, "whole.exr", &[]);
    let parts: Vec<PathBuf> = (0..3)
        .map(|k| render_cli(&dir, &format!("p{k}.exr"), &["--part", &format!("{k}/3")]))
        .collect();
    let other_seed = render_cli(&dir, "seed.exr", &["--part", "2/3", "--seed", "5"]);
    let s = |p: &PathBuf| p.to_string_lossy().into_owned();
    let merged = dir.join("merged.exr");
    let (ok, err) = rayflow(&[
        "merge",
        &s(&parts[0]),
        &s(&parts[1]),
        &s(&parts[2]),
        "-o",
        &s(&merged),
    ]);
    assert!(ok, "merge: {err}");
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        std::fs::read(&whole).unwrap(),
        "the merged EXR is the one-process EXR, byte for byte"
    );
    let bad = dir.join("bad.exr");
    for (what, list, names) in [
        ("a missing part", vec![&parts[0], &parts[1]], "missing 2/3"),
        (
            "a part given twice",
            vec![&parts[0], &parts[1], &parts[1]],
            "p1.exr",
        ),
        (
            "another seed's part",
            vec![&parts[0], &parts[1], &other_seed],
            "seed.exr",
        ),
        (
            "a whole render",
            vec![&parts[0], &parts[1], &whole],
            "whole.exr",
        ),
    ] {
        assert_merge_refused(what, &list, &bad, names);
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `render --samples A..B` renders samples A..B of every pixel: three ranges merge to the
/// one-process render within float rounding (each pixel's sums are added from three
/// parts), and a gap, an overlap, a range of another seed and a mix with an image part are
/// errors naming a file, with no output written.
#[test]
fn sample_ranges_merge_to_the_one_process_render_and_gaps_are_named() {
    let dir = std::env::temp_dir().join(format!("rayflow-samples-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let range = |name: &str, extra: &[&str]| -> PathBuf {
        let exr = dir.join(name);
        let mut args = vec![
            "render",
            "cornell",
            "--backend",
            "cpu",
            "--size",
            "40x24",
            "--quiet",
        ];
        let e = s(&exr);
        args.extend_from_slice(&["--exr", &e]);
        args.extend_from_slice(extra);
        let (ok, err) = rayflow(&args);
        assert!(ok, "rayflow {args:?}: {err}");
        exr
    };
    let whole = range("whole.exr", &["--spp", "8"]);
    let parts: Vec<PathBuf> = [(0, 3), (3, 5), (5, 8)]
        .iter()
        .map(|(a, b)| range(&format!("s{a}.exr"), &["--samples", &format!("{a}..{b}")]))
        .collect();
    let merged = dir.join("merged.exr");
    let (ok, err) = rayflow(&[
        "merge",
        &s(&parts[2]),
        &s(&parts[0]),
        &s(&parts[1]),
        "-o",
        &s(&merged),
    ]);
    assert!(ok, "merge: {err}");
    let out = Command::new(env!("CARGO_BIN_EXE_rayflow"))
        .args(["compare", &s(&merged), &s(&whole)])
        .output()
        .expect("compare");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let rel_mse: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("relMSE"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no relMSE in {text}"));
    eprintln!("three sample ranges against the one-process render: relMSE {rel_mse:e}");
    assert!(rel_mse < 1e-10, "relMSE {rel_mse}");

    let gap = range("gap.exr", &["--samples", "4..8"]);
    let overlap = range("overlap.exr", &["--samples", "2..8"]);
    let seed = range("seed.exr", &["--samples", "3..8", "--seed", "5"]);
    let image_part = range("p.exr", &["--spp", "8", "--part", "0/2"]);
    let bad = dir.join("bad.exr");
    for (what, list, names) in [
        ("a gap", vec![&parts[0], &gap], "samples 3..4 are missing"),
        ("an overlap", vec![&parts[0], &overlap], "overlap.exr"),
        ("another seed", vec![&parts[0], &seed], "seed.exr"),
        ("a part of the image", vec![&parts[0], &image_part], "p.exr"),
    ] {
        assert_merge_refused(what, &list, &bad, names);
    }
    // An empty range is refused by the argument parser (clap's usage error).
    let out = Command::new(env!("CARGO_BIN_EXE_rayflow"))
        .args(["render", "cornell", "--samples", "5..5", "--exr", &s(&bad)])
        .output()
        .expect("rayflow");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("5..5") && !bad.exists(),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
