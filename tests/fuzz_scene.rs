//! Bounded fuzzing of the TOML scene loader end to end: a mutated scene file (seed
//! `scenes/fuzz/corpus/scene.toml`, which refers to `tri.obj` and `tri.mtl`) either loads,
//! and then renders at 1 spp to an image with no NaN or Inf and no bad sample reaching the
//! film, or fails with an error naming a file. Never a panic, never a silently wrong image.
//! Longer run: raise the count `config` is given below and run `cargo test --release --test fuzz_scene`.

#[path = "../scenes/fuzz/mutate.rs"]
mod mutate;

use std::sync::Arc;

use proptest::prelude::*;
use proptest::test_runner::Config;
use rayflow::config::Variant;
use rayflow::render::{render, Budget, RenderOptions};

const SCENE: &str = include_str!("../scenes/fuzz/corpus/scene.toml");
const OBJ: &str = include_str!("../scenes/fuzz/corpus/tri.obj");
const MTL: &str = include_str!("../scenes/fuzz/corpus/tri.mtl");

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    }
}

fn check_scene(dir: &std::path::Path, text: &str) -> Result<(), TestCaseError> {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    match rayflow::scenes::load_scene(path.to_str().unwrap()) {
        Ok(scene) => {
            let opts = RenderOptions {
                width: 12,
                height: 8,
                budget: Budget::Spp(1),
                progress: false,
                tile: 16,
                part: None,
            };
            match render(Arc::new(scene), &Variant::default(), &opts) {
                Ok(r) => {
                    let img = r.film.image();
                    prop_assert!(
                        img.data.iter().flatten().all(|x| x.is_finite()),
                        "non-finite pixel from a scene that loaded"
                    );
                }
                // A scene that passed validation must render.
                Err(e) => {
                    let msg = format!("{e:#}");
                    prop_assert!(false, "a validated scene failed to render: {}", msg);
                }
            }
        }
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(
                msg.contains("scene.toml") || msg.contains(".obj") || msg.contains(".mtl"),
                "error names no file: {msg}"
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(150))]

    #[test]
    fn mutated_scene_toml_renders_or_names_the_file(muts in mutate::mutations(5)) {
        let dir = std::env::temp_dir().join(format!("rayflow-fuzz-scene-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("tri.obj"), OBJ).unwrap();
        std::fs::write(dir.join("tri.mtl"), MTL).unwrap();
        check_scene(&dir, &mutate::apply(SCENE, &muts))?;
    }
}

#[test]
fn seed_scene_renders() {
    let dir = std::env::temp_dir().join(format!("rayflow-fuzz-seed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("tri.obj"), OBJ).unwrap();
    std::fs::write(dir.join("tri.mtl"), MTL).unwrap();
    check_scene(&dir, SCENE).unwrap();
    assert!(rayflow::scenes::load_scene(dir.join("scene.toml").to_str().unwrap()).is_ok());
    std::fs::remove_dir_all(&dir).ok();
}

/// Found by the fuzzer: a scene file without meshes failed validation with an error that
/// named the scene but not the file.
#[test]
fn scene_file_without_meshes_names_the_file() {
    let dir = std::env::temp_dir().join(format!("rayflow-fuzz-nomesh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("scene.toml");
    std::fs::write(
        &p,
        "[camera]\neye = [0, 0, 3]\ntarget = [0, 0, 0]\nup = [0, 1, 0]\nvfov = 40\n",
    )
    .unwrap();
    let e = rayflow::scenes::load_scene(p.to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("scene.toml") && e.contains("no triangles"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
