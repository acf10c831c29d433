//! Scene names for the study: anything `rayflow render` accepts, plus the short names of the
//! test scenes in `shared/scenes` (`conference`, `bunny`, `dragon` = `dragon_res2`, …),
//! searched in the folder the caller names (`study accel --scene-dir DIR`),
//! `./shared/scenes`, `../shared/scenes` and next to the workspace.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use rayflow_scenes::Scene;

/// Relative paths inside a scenes folder for the short names.
const ALIASES: &[(&str, &str)] = &[
    ("conference", "conference"),
    ("bunny", "bunny/bunny.obj.gz"),
    ("bunny_lowpoly", "bunny/bunny_lowpoly.obj"),
    ("dragon", "dragon/dragon_res2.obj.gz"),
    ("dragon_res2", "dragon/dragon_res2.obj.gz"),
    ("dragon_res4", "dragon/dragon_res4.obj"),
    ("teapot", "teapot/teapot.obj"),
];

/// The folders searched for test scenes, in order: `first` (if given), then the shared
/// folders.
pub fn scene_roots(first: Option<&Path>) -> Vec<PathBuf> {
    let mut roots = Vec::new();
    if let Some(r) = first {
        roots.push(r.to_path_buf());
    }
    roots.push(PathBuf::from("shared/scenes"));
    roots.push(PathBuf::from("../shared/scenes"));
    roots.push(PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/scenes"
    )));
    roots.push(PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/shared/scenes"
    )));
    roots
}

/// Load `spec`: a built-in name or path first, then a short test-scene name searched in
/// `scene_dir` and the shared folders ([`scene_roots`]).
pub fn load_study_scene(spec: &str, scene_dir: Option<&Path>) -> Result<Scene> {
    let first = match rayflow_scenes::load_scene(spec) {
        Ok(s) => return Ok(s),
        Err(e) => e,
    };
    let rel = ALIASES
        .iter()
        .find(|(name, _)| *name == spec)
        .map(|(_, rel)| *rel)
        .unwrap_or(spec);
    for root in scene_roots(scene_dir) {
        let p = root.join(rel);
        if p.exists() {
            return Ok(rayflow_scenes::load_scene(&p.to_string_lossy())?);
        }
    }
    let searched: Vec<String> = scene_roots(scene_dir)
        .iter()
        .map(|r| r.display().to_string())
        .collect();
    bail!(
        "scene '{spec}': {first}; not a test scene either (short names: {}; searched {})",
        ALIASES.iter().map(|a| a.0).collect::<Vec<_>>().join(", "),
        searched.join(", ")
    )
}
