//! Built-in scenes, embedded so they need no files at run time: the Cornell box, the Cornell
//! box with the Newell teapot (both exactly the files in data/, with their camera.json), and
//! the furnace.

use crate::camera::parse_camera_json;
use crate::obj::parse_obj;
use crate::shapes::uv_sphere;
use crate::{Camera, Geometry, Material, ObjectInfo, Scene, SceneError, Vec3};

const NAMES: &[&str] = &["cornell", "cornell-teapot", "furnace"];

/// Names accepted by [`builtin`] (`furnace` also as `furnace:ALBEDO:LE`).
pub fn builtin_names() -> &'static [&'static str] {
    NAMES
}

/// A built-in scene by name, or None if `name` is not one. `cornell_teapot` is accepted for
/// `cornell-teapot`; `furnace:A:LE` (e.g. `furnace:0.5:1.0`) sets albedo and emission.
pub fn builtin(name: &str) -> Option<Result<Scene, SceneError>> {
    match name {
        "cornell" => Some(embedded(
            "cornell",
            include_str!("../data/cornell/scene.obj"),
            include_str!("../data/cornell/scene.mtl"),
            include_str!("../data/cornell/camera.json"),
        )),
        "cornell-teapot" | "cornell_teapot" => Some(embedded(
            "cornell-teapot",
            include_str!("../data/cornell_teapot/scene.obj"),
            include_str!("../data/cornell_teapot/scene.mtl"),
            include_str!("../data/cornell_teapot/camera.json"),
        )),
        "furnace" => Some(Ok(furnace(0.5, 1.0))),
        _ if name.starts_with("stress:") => Some(crate::stress::stress_scene(name)),
        _ => name
            .strip_prefix("furnace:")
            .map(|args| parse_furnace(name, args)),
    }
}

fn embedded(name: &str, obj: &str, mtl: &str, camera: &str) -> Result<Scene, SceneError> {
    let obj_file = format!("builtin {name}/scene.obj");
    let resolve = |lib: &str| -> Result<(String, String), SceneError> {
        if lib == "scene.mtl" {
            Ok((format!("builtin {name}/scene.mtl"), mtl.to_string()))
        } else {
            Err(SceneError::file(
                lib,
                "no such material library in the built-in scene",
            ))
        }
    };
    let (geometry, materials, objects) = parse_obj(&obj_file, obj, &resolve, "builtin")?;
    let (camera, width, height) =
        parse_camera_json(&format!("builtin {name}/camera.json"), camera)?;
    let scene = Scene {
        name: name.to_string(),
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
        textures: Vec::new(),
    };
    scene.validate()?;
    Ok(scene)
}

fn parse_furnace(spec: &str, args: &str) -> Result<Scene, SceneError> {
    let usage = "expected furnace:ALBEDO:LE, e.g. furnace:0.5:1.0";
    let mut parts = args.split(':');
    let mut num = |what: &str, default: f32| -> Result<f32, SceneError> {
        match parts.next() {
            None => Ok(default),
            Some(t) => t
                .trim()
                .parse::<f32>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| SceneError::file(spec, format!("bad {what} '{t}' ({usage})"))),
        }
    };
    let albedo = num("albedo", 0.5)?;
    let le = num("emission LE", 1.0)?;
    if parts.next().is_some() {
        return Err(SceneError::file(spec, format!("too many fields ({usage})")));
    }
    if !(0.0..1.0).contains(&albedo) {
        return Err(SceneError::file(
            spec,
            format!("albedo {albedo} must be in [0, 1) for a finite radiance Le/(1-a)"),
        ));
    }
    if le < 0.0 {
        return Err(SceneError::file(
            spec,
            format!("emission {le} must be >= 0"),
        ));
    }
    let mut scene = furnace(albedo, le);
    scene.name = spec.to_string();
    Ok(scene)
}

/// Furnace: a closed sphere (radius 1 at the origin, 2208 triangles) facing inward, every
/// triangle Lambert with albedo `albedo` and emitting `le`; the camera sits at the centre.
/// Every pixel's exact radiance is `le / (1 - albedo)`.
pub fn furnace(albedo: f32, le: f32) -> Scene {
    let (positions, triangles) = uv_sphere(Vec3::ZERO, 1.0, 48, 24, true);
    let mut material = Material::diffuse("furnace", Vec3::splat(albedo));
    material.ke = Vec3::splat(le);
    Scene {
        name: "furnace".into(),
        camera: Camera::look_at(Vec3::ZERO, Vec3::Z, Vec3::Y, 60.0),
        width: 32,
        height: 32,
        geometry: Geometry::from_mesh(positions, Vec::new(), triangles, 0, 0),
        materials: vec![material],
        objects: vec![ObjectInfo {
            name: "furnace_sphere".into(),
            source: "builtin".into(),
        }],
        point_lights: Vec::new(),
        spot_lights: Vec::new(),
        directional_lights: Vec::new(),
        warnings: Vec::new(),
        environment: None,
        textures: Vec::new(),
    }
}
