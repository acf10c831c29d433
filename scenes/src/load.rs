//! `load_scene`: built-in names, TOML scene files, scene folders and bare OBJ files.

use std::io::Read;
use std::path::Path;

use crate::camera::{auto_frame, load_camera_json, DEFAULT_FILM};
use crate::gltf_scene::{is_gltf_path, load_gltf};
use crate::{builtins, obj, toml_scene, Camera, Geometry, Scene, SceneError};

/// Read a whole text file; gzip data (magic 1f 8b) is decompressed. Invalid UTF-8 is an
/// error naming the line.
pub(crate) fn read_text(path: &Path) -> Result<String, SceneError> {
    let bytes = std::fs::read(path).map_err(|e| SceneError::io(path, e))?;
    let bytes = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::with_capacity(bytes.len() * 4);
        flate2::read::MultiGzDecoder::new(&bytes[..])
            .read_to_end(&mut out)
            .map_err(|e| SceneError::io(path, e))?;
        out
    } else {
        bytes
    };
    String::from_utf8(bytes).map_err(|e| {
        let upto = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..upto].iter().filter(|&&b| b == b'\n').count() + 1;
        SceneError::parse(&path.display().to_string(), line, "invalid UTF-8")
    })
}

/// The file name without `.gz` and `.obj`/`.toml`.
pub(crate) fn stem(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    let name = name.strip_suffix(".gz").unwrap_or(&name);
    let name = name.rsplit_once('.').map(|(a, _)| a).unwrap_or(name);
    name.to_string()
}

pub(crate) fn is_obj_path(path: &Path) -> bool {
    let n = path.to_string_lossy().to_ascii_lowercase();
    n.ends_with(".obj") || n.ends_with(".obj.gz")
}

/// Load a scene from a user-given string: a built-in name (`cornell`, `cornell-teapot`,
/// `furnace`, `furnace:ALBEDO:LE`), a TOML scene file (`*.toml`), a scene folder (an OBJ,
/// `scene.obj` if there are several, and optionally `camera.json`), or a bare `.obj` /
/// `.obj.gz` (camera framed on the bounding box from the +z side, 512×512), or a glTF file
/// (`.gltf`, `.glb`: its first perspective camera, else framed). The scene is validated.
pub fn load_scene(spec: &str) -> Result<Scene, SceneError> {
    if let Some(scene) = builtins::builtin(spec) {
        return scene;
    }
    let path = Path::new(spec);
    let lower = spec.to_ascii_lowercase();
    let scene = if path.is_dir() {
        load_folder(path)?
    } else if lower.ends_with(".toml") {
        toml_scene::load_toml(path)?
    } else if is_obj_path(path) {
        load_bare_obj(path, None)?
    } else if is_gltf_path(path) {
        load_bare_gltf(path)?
    } else if path.exists() {
        return Err(SceneError::file(
            spec,
            "unsupported scene file (expected .toml, .obj, .obj.gz, .gltf, .glb or a scene folder)",
        ));
    } else {
        return Err(SceneError::UnknownScene {
            spec: spec.to_string(),
            builtins: builtins::builtin_names().join(", "),
        });
    };
    // A scene read from a file that fails validation names the file it came from.
    scene.validate().map_err(|e| SceneError::In {
        file: spec.to_string(),
        source: Box::new(e),
    })?;
    Ok(scene)
}

/// An OBJ with a camera.json (or a framed camera).
fn load_bare_obj(path: &Path, camera_json: Option<&Path>) -> Result<Scene, SceneError> {
    let ((geometry, materials, objects), textures) = obj::load_obj_textured(path)?;
    let (camera, width, height) = match camera_json {
        Some(cj) => load_camera_json(cj)?,
        None => framed_on_bounds(path, &geometry)?,
    };
    Ok(Scene {
        name: stem(path),
        camera,
        width,
        height,
        geometry,
        materials,
        objects,
        point_lights: Vec::new(),
        spot_lights: Vec::new(),
        directional_lights: Vec::new(),
        warnings: Vec::new(),
        environment: None,
        textures,
    })
}

/// A camera framed on `geometry`'s bounds at the default film size, for files without one.
fn framed_on_bounds(path: &Path, geometry: &Geometry) -> Result<(Camera, u32, u32), SceneError> {
    let bounds = geometry
        .bounds()
        .ok_or_else(|| SceneError::file(path.display().to_string(), "no triangles"))?;
    Ok((
        auto_frame(bounds, DEFAULT_FILM.0, DEFAULT_FILM.1),
        DEFAULT_FILM.0,
        DEFAULT_FILM.1,
    ))
}

/// A glTF file: its first perspective camera, or one framed on its bounds (512×512).
fn load_bare_gltf(path: &Path) -> Result<Scene, SceneError> {
    let data = load_gltf(path, glam::Affine3A::IDENTITY, None)?;
    let (camera, width, height) = match data.view {
        Some(v) => v,
        None => framed_on_bounds(path, &data.geometry)?,
    };
    Ok(Scene {
        name: stem(path),
        camera,
        width,
        height,
        geometry: data.geometry,
        materials: data.materials,
        objects: data.objects,
        point_lights: data.point_lights,
        spot_lights: data.spot_lights,
        directional_lights: data.directional_lights,
        warnings: data.warnings,
        environment: None,
        textures: data.textures,
    })
}

/// A folder like ../shared/scenes/cornell: `scene.obj(.gz)` or its only OBJ, `camera.json`
/// if present.
fn load_folder(dir: &Path) -> Result<Scene, SceneError> {
    let entries = std::fs::read_dir(dir).map_err(|e| SceneError::io(dir, e))?;
    let mut objs: Vec<std::path::PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_file() && is_obj_path(p))
        .collect();
    objs.sort();
    let obj = match objs.iter().find(|p| stem(p) == "scene") {
        Some(p) => p.clone(),
        None if objs.len() == 1 => objs[0].clone(),
        None if objs.is_empty() => {
            return Err(SceneError::file(
                dir.display().to_string(),
                "scene folder holds no .obj or .obj.gz",
            ))
        }
        None => {
            let names: Vec<String> = objs
                .iter()
                .map(|p| {
                    p.file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .into_owned()
                })
                .collect();
            return Err(SceneError::file(
                dir.display().to_string(),
                format!(
                    "scene folder holds several OBJ files ({}) and no scene.obj: name one",
                    names.join(", ")
                ),
            ));
        }
    };
    let cj = dir.join("camera.json");
    let mut scene = load_bare_obj(&obj, cj.is_file().then_some(cj.as_path()))?;
    scene.name = dir
        .canonicalize()
        .ok()
        .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| dir.display().to_string());
    Ok(scene)
}
