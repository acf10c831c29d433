//! Bounded fuzzing of the OBJ and MTL loaders: seeds from `scenes/fuzz/corpus/`,
//! structured mutations from `scenes/fuzz/mutate.rs`. Every outcome must be either a scene
//! whose indices are in range and whose numbers are finite, or an error that names the
//! file (and, for a parse error, a line that exists). A panic fails the property.
//!
//! CI runs a bounded pass (the default case count); a longer run:
//! raise the count `config` is given below and run `cargo test --release -p rayflow-scenes --test fuzz`.

#[path = "../fuzz/mutate.rs"]
mod mutate;

use proptest::prelude::*;
use proptest::test_runner::Config;
use rayflow_scenes::{load_obj_str, SceneError};

const OBJ: &str = include_str!("../fuzz/corpus/tri.obj");
const MTL: &str = include_str!("../fuzz/corpus/tri.mtl");
const CORNELL_OBJ: &str = include_str!("../data/cornell/scene.obj");
const CORNELL_MTL: &str = include_str!("../data/cornell/scene.mtl");

/// `file:line:` of a parse error names a line that exists (or the one past the end, where
/// a truncated statement is reported).
fn check_error(e: &SceneError, files: &[(&str, &str)]) -> Result<(), TestCaseError> {
    let msg = e.to_string();
    prop_assert!(
        files.iter().any(|(name, _)| msg.contains(name)) || msg.contains(".mtl"),
        "error names no file: {msg}"
    );
    if let SceneError::Parse { file, line, .. } = e {
        let text = files
            .iter()
            .find(|(n, _)| n == file)
            .map(|(_, t)| *t)
            .unwrap_or("");
        let lines = text.split('\n').count();
        prop_assert!(
            *line >= 1 && *line <= lines + 1,
            "line {line} outside {file} ({lines} lines): {msg}"
        );
    }
    Ok(())
}

fn check_obj(obj: &str, mtl: &str) -> Result<(), TestCaseError> {
    match load_obj_str("fuzz.obj", obj, &[("tri.mtl", mtl), ("scene.mtl", mtl)]) {
        Ok((g, mats, objects)) => {
            let nv = g.positions.len() as u32;
            prop_assert!(g.triangles.iter().flatten().all(|&i| i < nv));
            prop_assert!(g.positions.iter().all(|p| p.is_finite()));
            prop_assert!(g.normals.is_empty() || g.normals.len() == g.positions.len());
            prop_assert!(g.normals.iter().all(|n| n.is_finite()));
            prop_assert_eq!(g.tri_material.len(), g.triangles.len());
            prop_assert!(g.tri_material.iter().all(|&m| (m as usize) < mats.len()));
            prop_assert!(g.tri_object.iter().all(|&o| (o as usize) < objects.len()));
            for m in &mats {
                prop_assert!(m.kd.is_finite() && m.ks.is_finite() && m.ke.is_finite());
            }
        }
        Err(e) => check_error(
            &e,
            &[("fuzz.obj", obj), ("tri.mtl", mtl), ("scene.mtl", mtl)],
        )?,
    }
    Ok(())
}

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    }
}

proptest! {
    #![proptest_config(config(400))]

    #[test]
    fn mutated_obj_loads_or_names_file_and_line(muts in mutate::mutations(6), cornell in any::<bool>()) {
        let (obj, mtl) = if cornell { (CORNELL_OBJ, CORNELL_MTL) } else { (OBJ, MTL) };
        let obj = mutate::apply(obj, &muts);
        check_obj(&obj.replace("mtllib scene.mtl", "mtllib tri.mtl"), mtl)?;
    }

    #[test]
    fn mutated_mtl_loads_or_names_file_and_line(muts in mutate::mutations(6)) {
        let mtl = mutate::apply(MTL, &muts);
        check_obj(OBJ, &mtl)?;
    }
}

/// Every corpus file (seeds and the reproducers of past failures) goes through the same
/// checks unmutated.
#[test]
fn corpus_files_load_or_fail_cleanly() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        let text = std::fs::read_to_string(&p).unwrap_or_default();
        match p.extension().and_then(|e| e.to_str()) {
            Some("obj") => check_obj(&text, MTL).unwrap(),
            Some("mtl") => check_obj(OBJ, &text).unwrap(),
            _ => continue,
        }
        n += 1;
    }
    assert!(n >= 2, "corpus in {} is missing", dir.display());
}

/// The mutations are neither all harmless nor all fatal: a fuzzer that only ever reaches
/// the error path (or never does) tests nothing.
#[test]
fn mutations_reach_both_accepting_and_refusing_paths() {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = mutate::mutations(3);
    let (mut ok, mut err) = (0, 0);
    for _ in 0..400 {
        let muts = strategy.new_tree(&mut runner).unwrap().current();
        match load_obj_str("fuzz.obj", &mutate::apply(OBJ, &muts), &[("tri.mtl", MTL)]) {
            Ok(_) => ok += 1,
            Err(_) => err += 1,
        }
    }
    assert!(ok >= 40 && err >= 40, "{ok} loaded, {err} refused");
}
