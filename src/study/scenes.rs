//! Scene names for the study: anything `rayflow render` accepts, plus the short names of the
//! test scenes in `shared/scenes` (`conference`, `bunny`, `dragon` = `dragon_res2`, …),
//! searched in `$RAYFLOW_SCENES`, `./shared/scenes`, `../shared/scenes` and next to the
//! workspace.

use std::path::PathBuf;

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

/// The folders searched for test scenes, in order.
pub fn scene_roots() -> Vec<PathBuf> {
    let mut roots = Vec::new();
    if let Ok(r) = std::env::var("RAYFLOW_SCENES") {
        roots.push(PathBuf::from(r));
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

/// Load `spec`: a built-in name or path first, then a short test-scene name.
pub fn load_study_scene(spec: &str) -> Result<Scene> {
    let first = match rayflow_scenes::load_scene(spec) {
        Ok(s) => return Ok(s),
        Err(e) => e,
    };
    let rel = ALIASES
        .iter()
        .find(|(name, _)| *name == spec)
        .map(|(_, rel)| *rel)
        .unwrap_or(spec);
    for root in scene_roots() {
        let p = root.join(rel);
        if p.exists() {
            return Ok(rayflow_scenes::load_scene(&p.to_string_lossy())?);
        }
    }
    let searched: Vec<String> = scene_roots()
        .iter()
        .map(|r| r.display().to_string())
        .collect();
    bail!(
        "scene '{spec}': {first}; not a test scene either (short names: {}; searched {})",
        ALIASES.iter().map(|a| a.0).collect::<Vec<_>>().join(", "),
        searched.join(", ")
    )
}
