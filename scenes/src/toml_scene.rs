//! TOML scene files: camera, film, meshes (OBJ files, built-ins, generated shapes) with
//! transforms and material overrides, materials, point, spot, directional and quad lights. Every table denies
//! unknown keys; errors name the file and the line. Paths are relative to the TOML file.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::ops::Range;
use std::path::Path;

use glam::{Affine3A, Mat3};
use serde::Deserialize;
use toml::Spanned;

use crate::camera::{auto_frame, DEFAULT_FILM, DEFAULT_VFOV};
use crate::gltf_scene::{is_gltf_path, load_gltf};
use crate::load::{read_text, stem};
use crate::material::{default_kd, derive_kind, kind_illum, DEFAULT_IOR, DEFAULT_NS};
use crate::shapes::{box_mesh, uv_sphere};
use crate::toml_instance::{check_moving_emitters, place_instances, InstanceSpec, Prototypes};
use crate::{
    builtins, load_env_map, obj, Camera, DirectionalLight, Environment, Geometry, Material,
    MaterialKind, ObjectInfo, PointLight, Scene, SceneError, SpotLight, Texture, Vec3,
};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    name: Option<String>,
    camera: Option<Spanned<CameraSpec>>,
    film: Option<FilmSpec>,
    #[serde(default)]
    mesh: Vec<Spanned<MeshSpec>>,
    #[serde(default)]
    material: BTreeMap<String, Spanned<MaterialSpec>>,
    #[serde(default)]
    light: Vec<Spanned<LightSpec>>,
    #[serde(default)]
    instance: Vec<Spanned<InstanceSpec>>,
    environment: Option<Spanned<EnvSpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvSpec {
    radiance: Option<[f32; 3]>,
    map: Option<String>,
    scale: Option<f32>,
    rotation: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraSpec {
    eye: [f32; 3],
    target: [f32; 3],
    up: Option<[f32; 3]>,
    #[serde(alias = "vfov_deg")]
    vfov: Option<f32>,
    aperture: Option<f32>,
    focus_distance: Option<f32>,
    shutter: Option<[f32; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FilmSpec {
    width: u32,
    height: u32,
}

#[derive(Deserialize, Clone)]
#[serde(untagged)]
pub(crate) enum Scale {
    Uniform(f32),
    Axes([f32; 3]),
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct MeshSpec {
    file: Option<String>,
    builtin: Option<String>,
    shape: Option<String>,
    name: Option<String>,
    // sphere
    center: Option<[f32; 3]>,
    radius: Option<f32>,
    segments: Option<u32>,
    rings: Option<u32>,
    inward: Option<bool>,
    smooth: Option<bool>,
    // box
    min: Option<[f32; 3]>,
    max: Option<[f32; 3]>,
    // transform
    translate: Option<[f32; 3]>,
    rotate_y_deg: Option<f32>,
    rotate: Option<[f32; 3]>,
    scale: Option<Scale>,
    material: Option<String>,
    /// The glTF camera (by camera or node name) a glTF `file` gives the scene.
    camera: Option<String>,
    /// Placed only by `[[instance]]` tables (toml_instance.rs).
    prototype: Option<bool>,
}

#[derive(Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "lowercase")]
enum KindSpec {
    Diffuse,
    Glossy,
    Mirror,
    Dielectric,
}

impl From<KindSpec> for MaterialKind {
    fn from(k: KindSpec) -> Self {
        match k {
            KindSpec::Diffuse => MaterialKind::Diffuse,
            KindSpec::Glossy => MaterialKind::Glossy,
            KindSpec::Mirror => MaterialKind::Mirror,
            KindSpec::Dielectric => MaterialKind::Dielectric,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialSpec {
    kd: Option<[f32; 3]>,
    ks: Option<[f32; 3]>,
    ns: Option<f32>,
    ke: Option<[f32; 3]>,
    ior: Option<f32>,
    kind: Option<KindSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LightSpec {
    #[serde(rename = "type")]
    kind: String,
    name: Option<String>,
    // point, spot
    position: Option<[f32; 3]>,
    intensity: Option<[f32; 3]>,
    // spot, directional
    direction: Option<[f32; 3]>,
    // spot (degrees)
    inner_angle: Option<f32>,
    outer_angle: Option<f32>,
    // directional
    irradiance: Option<[f32; 3]>,
    // quad
    corner: Option<[f32; 3]>,
    edge1: Option<[f32; 3]>,
    edge2: Option<[f32; 3]>,
    radiance: Option<[f32; 3]>,
}

/// 1-based line of a byte offset.
fn line_at(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

pub(crate) struct Ctx<'a> {
    file: String,
    text: &'a str,
    dir: &'a Path,
}

impl Ctx<'_> {
    pub(crate) fn err(&self, span: &Range<usize>, msg: impl Into<String>) -> SceneError {
        SceneError::parse(&self.file, line_at(self.text, span.start), msg)
    }
}

pub(crate) fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::from_array(a)
}

fn check_color(
    ctx: &Ctx,
    span: &Range<usize>,
    what: &str,
    c: Option<[f32; 3]>,
) -> Result<(), SceneError> {
    match c {
        Some(c) if c.iter().any(|x| !x.is_finite() || *x < 0.0) => {
            Err(ctx.err(span, format!("{what} must be finite and >= 0")))
        }
        _ => Ok(()),
    }
}

fn check_material_spec(
    ctx: &Ctx,
    name: &str,
    spec: &Spanned<MaterialSpec>,
) -> Result<(), SceneError> {
    let (m, span) = (spec.get_ref(), spec.span());
    for (what, c) in [("kd", m.kd), ("ks", m.ks), ("ke", m.ke)] {
        check_color(ctx, &span, &format!("material '{name}': {what}"), c)?;
    }
    if m.ns.is_some_and(|ns| !(ns >= 0.0 && ns.is_finite())) {
        return Err(ctx.err(
            &span,
            format!("material '{name}': ns must be finite and >= 0"),
        ));
    }
    if m.ior.is_some_and(|ior| !(ior > 0.0 && ior.is_finite())) {
        return Err(ctx.err(
            &span,
            format!("material '{name}': ior must be finite and > 0"),
        ));
    }
    Ok(())
}

/// A material defined entirely by its TOML table.
fn new_material(name: &str, m: &MaterialSpec) -> Material {
    let ks = m.ks.map(v3).unwrap_or(Vec3::ZERO);
    let kd =
        m.kd.map(v3)
            .unwrap_or_else(|| default_kd(m.ks.is_some(), m.ke.is_some()));
    let kind = m
        .kind
        .map(MaterialKind::from)
        .unwrap_or_else(|| derive_kind(None, ks));
    Material::new(
        name,
        kind,
        kd,
        ks,
        m.ns.unwrap_or(DEFAULT_NS),
        m.ke.map(v3).unwrap_or(Vec3::ZERO),
        m.ior.unwrap_or(DEFAULT_IOR),
    )
}

/// An MTL material with the fields a TOML table gives replaced. Without `kind`, a mirror or
/// dielectric stays one; otherwise the kind follows the new `ks`.
fn override_material(orig: &Material, m: &MaterialSpec) -> Material {
    let ks = m.ks.map(v3).unwrap_or(orig.ks);
    let kind = m
        .kind
        .map(MaterialKind::from)
        .unwrap_or_else(|| derive_kind(kind_illum(orig.kind), ks));
    let mut out = Material::new(
        orig.name.clone(),
        kind,
        m.kd.map(v3).unwrap_or(orig.kd),
        ks,
        m.ns.unwrap_or(orig.ns),
        m.ke.map(v3).unwrap_or(orig.ke),
        m.ior.unwrap_or(orig.ior),
    )
    .with_kd_texture(orig.kd_texture)
    .with_normal_texture(orig.normal_texture);
    out.emissive_texture = orig.emissive_texture;
    // A metallic-roughness texture decides kd, ks and α at every hit: it holds while the
    // table leaves the BSDF alone.
    if m.kind.is_none() && m.kd.is_none() && m.ks.is_none() && m.ns.is_none() {
        out.metal_rough = orig.metal_rough;
    }
    out
}

fn environment_of(ctx: &Ctx, spec: &Spanned<EnvSpec>) -> Result<Environment, SceneError> {
    let (e, span) = (spec.get_ref(), spec.span());
    if e.radiance.is_none() && e.map.is_none() {
        return Err(ctx.err(&span, "[environment] needs radiance or map"));
    }
    check_color(ctx, &span, "environment radiance", e.radiance)?;
    let scale = e.scale.unwrap_or(1.0);
    if !(scale >= 0.0 && scale.is_finite()) {
        return Err(ctx.err(&span, "environment scale must be finite and >= 0"));
    }
    let rotation = e.rotation.unwrap_or(0.0);
    if !rotation.is_finite() {
        return Err(ctx.err(&span, "environment rotation must be finite"));
    }
    let map = match &e.map {
        Some(file) => {
            let path = ctx.dir.join(file);
            if !path.is_file() {
                return Err(ctx.err(
                    &span,
                    format!("environment map '{file}' not found ({})", path.display()),
                ));
            }
            Some(load_env_map(&path).map_err(|err| err.within(ctx.file.clone()))?)
        }
        None => None,
    };
    Ok(Environment {
        radiance: e.radiance.map(v3).unwrap_or(Vec3::ONE) * scale,
        map,
        rotation_deg: rotation,
    })
}

fn transform_of(
    ctx: &Ctx,
    span: &Range<usize>,
    m: &MeshSpec,
) -> Result<Option<Affine3A>, SceneError> {
    if m.translate.is_none() && m.rotate.is_none() && m.rotate_y_deg.is_none() && m.scale.is_none()
    {
        return Ok(None);
    }
    if m.rotate.is_some() && m.rotate_y_deg.is_some() {
        return Err(ctx.err(span, "give either rotate or rotate_y_deg, not both"));
    }
    let scale = match &m.scale {
        None => Vec3::ONE,
        Some(Scale::Uniform(s)) => Vec3::splat(*s),
        Some(Scale::Axes(a)) => v3(*a),
    };
    if !scale.is_finite() || scale.x == 0.0 || scale.y == 0.0 || scale.z == 0.0 {
        return Err(ctx.err(span, "scale must be finite and non-zero"));
    }
    let r = match (m.rotate, m.rotate_y_deg) {
        (Some([ax, ay, az]), _) => {
            Mat3::from_rotation_z(az.to_radians())
                * Mat3::from_rotation_y(ay.to_radians())
                * Mat3::from_rotation_x(ax.to_radians())
        }
        (None, Some(y)) => Mat3::from_rotation_y(y.to_radians()),
        (None, None) => Mat3::IDENTITY,
    };
    let t = m.translate.map(v3).unwrap_or(Vec3::ZERO);
    let affine = Affine3A::from_mat3_translation(r * Mat3::from_diagonal(scale), t);
    if !affine.is_finite() {
        return Err(ctx.err(span, "transform is not finite"));
    }
    Ok(Some(affine))
}

/// Keys given that do not belong to this kind of mesh.
fn stray_keys(m: &MeshSpec, kind: &str) -> Vec<&'static str> {
    let sphere = [
        ("center", m.center.is_some()),
        ("radius", m.radius.is_some()),
        ("segments", m.segments.is_some()),
        ("rings", m.rings.is_some()),
        ("inward", m.inward.is_some()),
    ];
    let boxk = [("min", m.min.is_some()), ("max", m.max.is_some())];
    let mut out = Vec::new();
    if kind != "sphere" {
        out.extend(sphere.iter().filter(|k| k.1).map(|k| k.0));
    }
    if kind != "box" {
        out.extend(boxk.iter().filter(|k| k.1).map(|k| k.0));
    }
    // `smooth` is the sphere's radial normals, or `false` on a file: its normals dropped.
    if m.smooth.is_some() && kind != "sphere" && kind != "file" {
        out.push("smooth");
    }
    let gltf_file = m
        .file
        .as_deref()
        .is_some_and(|f| is_gltf_path(Path::new(f)));
    if m.camera.is_some() && !gltf_file {
        out.push("camera (a glTF file's camera)");
    }
    out
}

struct Piece {
    geometry: Geometry,
    materials: Vec<Material>,
    objects: Vec<ObjectInfo>,
    /// Camera and film of a built-in or a glTF file.
    view: Option<(Camera, u32, u32)>,
    point_lights: Vec<PointLight>,
    spot_lights: Vec<SpotLight>,
    directional_lights: Vec<DirectionalLight>,
    warnings: Vec<String>,
    textures: Vec<Texture>,
}

fn load_mesh(ctx: &Ctx, index: usize, spec: &Spanned<MeshSpec>) -> Result<Piece, SceneError> {
    let (m, span) = (spec.get_ref(), spec.span());
    let sources = [m.file.is_some(), m.builtin.is_some(), m.shape.is_some()]
        .iter()
        .filter(|&&b| b)
        .count();
    if sources != 1 {
        return Err(ctx.err(
            &span,
            "a [[mesh]] needs exactly one of file, builtin or shape",
        ));
    }
    let kind = m
        .shape
        .as_deref()
        .unwrap_or(if m.file.is_some() { "file" } else { "builtin" });
    let stray = stray_keys(m, kind);
    if !stray.is_empty() {
        return Err(ctx.err(
            &span,
            format!(
                "key(s) {} do not apply to this mesh ({kind})",
                stray.join(", ")
            ),
        ));
    }
    let transform = transform_of(ctx, &span, m)?;
    let mut transformed = false;
    let mut piece = if let Some(file) = &m.file {
        let path = ctx.dir.join(file);
        if !path.is_file() {
            return Err(ctx.err(
                &span,
                format!("mesh file '{file}' not found ({})", path.display()),
            ));
        }
        if is_gltf_path(&path) {
            // The transform goes in as the nodes' root, so instances keep their poses.
            transformed = true;
            let data = load_gltf(
                &path,
                transform.unwrap_or(Affine3A::IDENTITY),
                m.camera.as_deref(),
            )
            .map_err(|e| e.within(ctx.file.clone()))?;
            let mut geometry = data.geometry;
            if m.smooth == Some(false) {
                geometry = geometry.with_flat_normals();
                for mesh in &mut geometry.instancing.meshes {
                    *mesh = std::mem::take(mesh).with_flat_normals();
                }
            }
            Piece {
                geometry,
                materials: data.materials,
                objects: data.objects,
                view: data.view,
                point_lights: data.point_lights,
                spot_lights: data.spot_lights,
                directional_lights: data.directional_lights,
                warnings: data.warnings,
                textures: data.textures,
            }
        } else {
            let ((mut geometry, materials, objects), textures) =
                obj::load_obj_textured(&path).map_err(|e| e.within(ctx.file.clone()))?;
            if m.smooth == Some(false) {
                geometry = geometry.with_flat_normals();
            }
            Piece {
                geometry,
                materials,
                objects,
                view: None,
                point_lights: Vec::new(),
                spot_lights: Vec::new(),
                directional_lights: Vec::new(),
                warnings: Vec::new(),
                textures,
            }
        }
    } else if let Some(name) = &m.builtin {
        let scene = match builtins::builtin(name) {
            Some(s) => s.map_err(|e| e.within(ctx.file.clone()))?,
            None => {
                return Err(ctx.err(
                    &span,
                    format!(
                        "unknown built-in '{name}' (built-ins: {})",
                        builtins::builtin_names().join(", ")
                    ),
                ))
            }
        };
        Piece {
            geometry: scene.geometry,
            materials: scene.materials,
            objects: scene.objects,
            view: Some((scene.camera, scene.width, scene.height)),
            point_lights: scene.point_lights,
            spot_lights: scene.spot_lights,
            directional_lights: scene.directional_lights,
            warnings: scene.warnings,
            textures: scene.textures,
        }
    } else {
        let shape = m.shape.as_deref().unwrap_or_default();
        let (positions, triangles, normals) = match shape {
            "sphere" => {
                let radius = m
                    .radius
                    .ok_or_else(|| ctx.err(&span, "shape = \"sphere\" needs radius"))?;
                let center = v3(m.center.unwrap_or([0.0; 3]));
                if !(radius > 0.0 && radius.is_finite() && center.is_finite()) {
                    return Err(
                        ctx.err(&span, "sphere radius must be finite and > 0, centre finite")
                    );
                }
                let (segments, rings) = (m.segments.unwrap_or(64), m.rings.unwrap_or(32));
                if !(3..=4096).contains(&segments) || !(2..=4096).contains(&rings) {
                    return Err(ctx.err(
                        &span,
                        "sphere segments must be in 3..=4096 and rings in 2..=4096",
                    ));
                }
                let inward = m.inward.unwrap_or(false);
                let (p, t) = uv_sphere(center, radius, segments, rings, inward);
                let n = if m.smooth.unwrap_or(true) {
                    let sign = if inward { -1.0 } else { 1.0 };
                    p.iter()
                        .map(|&q| sign * (q - center).normalize_or(Vec3::Y))
                        .collect()
                } else {
                    Vec::new()
                };
                (p, t, n)
            }
            "box" => {
                let (Some(lo), Some(hi)) = (m.min, m.max) else {
                    return Err(ctx.err(&span, "shape = \"box\" needs min and max"));
                };
                let (lo, hi) = (v3(lo), v3(hi));
                if !(lo.is_finite() && hi.is_finite() && lo.cmplt(hi).all()) {
                    return Err(
                        ctx.err(&span, "box min must be finite and below max on every axis")
                    );
                }
                let (p, t) = box_mesh(lo, hi);
                (p, t, Vec::new())
            }
            other => {
                return Err(ctx.err(
                    &span,
                    format!("unknown shape '{other}' (shapes: sphere, box)"),
                ))
            }
        };
        Piece {
            geometry: Geometry::from_mesh(positions, normals, triangles, 0, 0),
            materials: vec![Material::default_grey()],
            objects: vec![ObjectInfo {
                name: m.name.clone().unwrap_or_else(|| format!("{shape}{index}")),
                source: ctx.file.clone(),
            }],
            view: None,
            point_lights: Vec::new(),
            spot_lights: Vec::new(),
            directional_lights: Vec::new(),
            warnings: Vec::new(),
            textures: Vec::new(),
        }
    };
    if let Some(name) = &m.name {
        if m.shape.is_none() {
            for o in &mut piece.objects {
                o.name = format!("{name}.{}", o.name);
            }
        }
    }
    if let (Some(t), false) = (transform, transformed) {
        piece.geometry.transform(t);
    }
    Ok(piece)
}

/// "light N" or "light 'name'" for errors.
fn light_label(l: &LightSpec, index: usize) -> String {
    match &l.name {
        Some(n) => format!("light '{n}'"),
        None => format!("light {index}"),
    }
}

/// An error unless `l` sets only keys of `allowed` (besides type and name).
fn only_keys(
    ctx: &Ctx,
    span: &Range<usize>,
    l: &LightSpec,
    kind: &str,
    allowed: &[&str],
) -> Result<(), SceneError> {
    let set = [
        ("position", l.position.is_some()),
        ("intensity", l.intensity.is_some()),
        ("direction", l.direction.is_some()),
        ("inner_angle", l.inner_angle.is_some()),
        ("outer_angle", l.outer_angle.is_some()),
        ("irradiance", l.irradiance.is_some()),
        ("corner", l.corner.is_some()),
        ("edge1", l.edge1.is_some()),
        ("edge2", l.edge2.is_some()),
        ("radiance", l.radiance.is_some()),
    ];
    let stray: Vec<&str> = set
        .iter()
        .filter(|(k, on)| *on && !allowed.contains(k))
        .map(|(k, _)| *k)
        .collect();
    if stray.is_empty() {
        Ok(())
    } else {
        Err(ctx.err(
            span,
            format!(
                "a {kind} light takes {} only, not {}",
                allowed.join(", "),
                stray.join(", ")
            ),
        ))
    }
}

/// A unit direction from a `direction` key: finite and not zero.
fn light_direction(
    ctx: &Ctx,
    span: &Range<usize>,
    label: &str,
    d: [f32; 3],
) -> Result<Vec3, SceneError> {
    let d = v3(d);
    match d.try_normalize() {
        Some(u) if d.is_finite() => Ok(u),
        _ => Err(ctx.err(
            span,
            format!(
                "{label}: direction [{}, {}, {}] must be finite and not zero",
                d.x, d.y, d.z
            ),
        )),
    }
}

fn spot_light(
    ctx: &Ctx,
    span: &Range<usize>,
    label: &str,
    l: &LightSpec,
) -> Result<SpotLight, SceneError> {
    let (Some(p), Some(d), Some(intensity)) = (l.position, l.direction, l.intensity) else {
        return Err(ctx.err(
            span,
            format!("{label}: a spot light needs position, direction and intensity"),
        ));
    };
    check_color(ctx, span, &format!("{label}: intensity"), Some(intensity))?;
    if !v3(p).is_finite() {
        return Err(ctx.err(span, format!("{label}: position must be finite")));
    }
    let direction = light_direction(ctx, span, label, d)?;
    let inner = l.inner_angle.unwrap_or(0.0);
    let outer = l.outer_angle.unwrap_or(45.0);
    crate::validate::spot_cone(inner.to_radians(), outer.to_radians()).map_err(|why| {
        ctx.err(
            span,
            format!("{label}: inner_angle {inner}, outer_angle {outer}: {why}"),
        )
    })?;
    Ok(SpotLight {
        position: v3(p),
        direction,
        intensity: v3(intensity),
        inner_angle: inner.to_radians(),
        outer_angle: outer.to_radians(),
    })
}

fn directional_light(
    ctx: &Ctx,
    span: &Range<usize>,
    label: &str,
    l: &LightSpec,
) -> Result<DirectionalLight, SceneError> {
    let (Some(d), Some(irradiance)) = (l.direction, l.irradiance) else {
        return Err(ctx.err(
            span,
            format!("{label}: a directional light needs direction and irradiance"),
        ));
    };
    check_color(ctx, span, &format!("{label}: irradiance"), Some(irradiance))?;
    Ok(DirectionalLight {
        direction: light_direction(ctx, span, label, d)?,
        irradiance: v3(irradiance),
    })
}

/// Two emissive triangles (corner, corner+e1, corner+e1+e2, corner+e2), front face along
/// cross(edge1, edge2).
fn quad_light(
    ctx: &Ctx,
    span: &Range<usize>,
    l: &LightSpec,
) -> Result<(Geometry, Vec3), SceneError> {
    let (Some(c), Some(e1), Some(e2), Some(radiance)) = (l.corner, l.edge1, l.edge2, l.radiance)
    else {
        return Err(ctx.err(span, "a quad light needs corner, edge1, edge2 and radiance"));
    };
    let (c, e1, e2) = (v3(c), v3(e1), v3(e2));
    check_color(ctx, span, "quad light radiance", Some(radiance))?;
    if !(c.is_finite() && e1.is_finite() && e2.is_finite()) || e1.cross(e2).length_squared() == 0.0
    {
        return Err(ctx.err(
            span,
            "quad light corner and edges must be finite, the edges not parallel",
        ));
    }
    let positions = vec![c, c + e1, c + e1 + e2, c + e2];
    Ok((
        Geometry::from_mesh(positions, Vec::new(), vec![[0, 1, 2], [0, 2, 3]], 0, 0),
        v3(radiance),
    ))
}

pub(crate) fn load_toml(path: &Path) -> Result<Scene, SceneError> {
    let text = read_text(path)?;
    let file = path.display().to_string();
    let dir = path.parent().unwrap_or(Path::new(""));
    let ctx = Ctx {
        file: file.clone(),
        text: &text,
        dir,
    };
    let sf: SceneFile = toml::from_str(&text).map_err(|e| match e.span() {
        Some(span) => SceneError::parse(&file, line_at(&text, span.start), e.message().trim()),
        None => SceneError::file(&file, e.to_string()),
    })?;
    for (name, spec) in &sf.material {
        check_material_spec(&ctx, name, spec)?;
    }

    let mut geometry = Geometry::default();
    let mut materials: Vec<Material> = Vec::new();
    let mut objects: Vec<ObjectInfo> = Vec::new();
    let mut view: Option<(Camera, u32, u32)> = None;
    let mut used: HashSet<&str> = HashSet::new();
    let mut standalone: HashMap<&str, u32> = HashMap::new();
    let mut prototypes = Prototypes::default();
    let mut point_lights = Vec::new();
    let mut spot_lights = Vec::new();
    let mut directional_lights = Vec::new();
    let mut warnings = Vec::new();
    let mut textures: Vec<Texture> = Vec::new();

    for (i, spec) in sf.mesh.iter().enumerate() {
        let piece = load_mesh(&ctx, i, spec)?;
        view = view.or(piece.view);
        point_lights.extend(piece.point_lights);
        spot_lights.extend(piece.spot_lights);
        directional_lights.extend(piece.directional_lights);
        warnings.extend(piece.warnings);
        let texture_offset = textures.len() as u32;
        textures.extend(piece.textures);
        let mut piece_materials = piece.materials;
        for m in &mut piece_materials {
            m.offset_textures(texture_offset);
        }
        let object_offset = objects.len() as u32;
        objects.extend(piece.objects);
        let (mut g, material_offset) = match &spec.get_ref().material {
            Some(mname) => {
                let Some((key, mspec)) = sf.material.get_key_value(mname) else {
                    return Err(ctx.err(
                        &spec.span(),
                        format!("material '{mname}' is not defined by a [material.{mname}] table"),
                    ));
                };
                used.insert(key.as_str());
                let idx = *standalone.entry(key.as_str()).or_insert_with(|| {
                    materials.push(new_material(key, mspec.get_ref()));
                    (materials.len() - 1) as u32
                });
                let mut g = piece.geometry;
                g.tri_material.iter_mut().for_each(|m| *m = 0);
                // (`append` shifts the instances' meshes by the offset as it does the rest.)
                for mesh in &mut g.instancing.meshes {
                    mesh.tri_material.iter_mut().for_each(|m| *m = 0);
                }
                (g, idx)
            }
            None => {
                let offset = materials.len() as u32;
                materials.extend(piece_materials);
                (piece.geometry, offset)
            }
        };
        if spec.get_ref().prototype == Some(true) {
            g.tri_material
                .iter_mut()
                .for_each(|m| *m += material_offset);
            g.tri_object.iter_mut().for_each(|o| *o += object_offset);
            prototypes.add(&ctx, &spec.span(), spec.get_ref().name.as_deref(), g)?;
        } else {
            geometry.append(g, material_offset, object_offset);
        }
    }
    place_instances(&ctx, &sf.instance, &mut prototypes, &mut geometry)?;

    for (i, spec) in sf.light.iter().enumerate() {
        let (l, span) = (spec.get_ref(), spec.span());
        match l.kind.as_str() {
            "point" => {
                only_keys(&ctx, &span, l, "point", &["position", "intensity"])?;
                let (Some(p), Some(intensity)) = (l.position, l.intensity) else {
                    return Err(ctx.err(&span, "a point light needs position and intensity"));
                };
                check_color(&ctx, &span, "point light intensity", Some(intensity))?;
                if !v3(p).is_finite() {
                    return Err(ctx.err(&span, "point light position must be finite"));
                }
                point_lights.push(PointLight {
                    position: v3(p),
                    intensity: v3(intensity),
                });
            }
            "spot" => {
                only_keys(
                    &ctx,
                    &span,
                    l,
                    "spot",
                    &[
                        "position",
                        "direction",
                        "intensity",
                        "inner_angle",
                        "outer_angle",
                    ],
                )?;
                spot_lights.push(spot_light(&ctx, &span, &light_label(l, i), l)?);
            }
            "directional" => {
                only_keys(&ctx, &span, l, "directional", &["direction", "irradiance"])?;
                directional_lights.push(directional_light(&ctx, &span, &light_label(l, i), l)?);
            }
            "quad" => {
                only_keys(
                    &ctx,
                    &span,
                    l,
                    "quad",
                    &["corner", "edge1", "edge2", "radiance"],
                )?;
                let (g, radiance) = quad_light(&ctx, &span, l)?;
                let name = l.name.clone().unwrap_or_else(|| format!("quad_light{i}"));
                let mut m = Material::diffuse(name.clone(), Vec3::ZERO);
                m.ke = radiance;
                materials.push(m);
                objects.push(ObjectInfo {
                    name,
                    source: file.clone(),
                });
                geometry.append(g, (materials.len() - 1) as u32, (objects.len() - 1) as u32);
            }
            other => {
                return Err(ctx.err(
                    &span,
                    format!("unknown light type '{other}' (types: point, spot, directional, quad)"),
                ))
            }
        }
    }

    // Overrides of MTL materials by name.
    let standalone_ids: HashSet<u32> = standalone.values().copied().collect();
    for (name, spec) in &sf.material {
        for (i, m) in materials.iter_mut().enumerate() {
            if m.name == *name && !standalone_ids.contains(&(i as u32)) {
                *m = override_material(m, spec.get_ref());
                used.insert(name.as_str());
            }
        }
    }
    if let Some((name, spec)) = sf.material.iter().find(|(n, _)| !used.contains(n.as_str())) {
        return Err(ctx.err(
            &spec.span(),
            format!("material '{name}' overrides no material of the meshes and no mesh uses it"),
        ));
    }

    let (width, height) = match &sf.film {
        Some(f) => (f.width, f.height),
        None => view.map(|v| (v.1, v.2)).unwrap_or(DEFAULT_FILM),
    };
    let camera = match &sf.camera {
        Some(spanned) => {
            let c = spanned.get_ref();
            let mut cam = Camera::look_at(
                v3(c.eye),
                v3(c.target),
                c.up.map(v3).unwrap_or(Vec3::Y),
                c.vfov.unwrap_or(DEFAULT_VFOV),
            );
            cam.aperture = c.aperture.unwrap_or(0.0);
            if let Some(f) = c.focus_distance {
                cam.focus_distance = f;
            }
            if let Some(s) = c.shutter {
                if !(s[0].is_finite() && s[1].is_finite() && s[1] >= s[0]) {
                    return Err(ctx.err(
                        &spanned.span(),
                        format!(
                            "camera shutter [{}, {}] must be finite with close >= open",
                            s[0], s[1]
                        ),
                    ));
                }
                cam.shutter = s;
            }
            cam
        }
        None => match view {
            Some(v) => v.0,
            None => auto_frame(
                geometry.bounds().unwrap_or((Vec3::ZERO, Vec3::ONE)),
                width,
                height,
            ),
        },
    };
    check_moving_emitters(&ctx, &sf.instance, &geometry, &materials)?;
    let environment = sf
        .environment
        .as_ref()
        .map(|e| environment_of(&ctx, e))
        .transpose()?;
    geometry.repair_normals();
    for mesh in &mut geometry.instancing.meshes {
        mesh.repair_normals();
    }
    Ok(Scene {
        name: sf.name.unwrap_or_else(|| stem(path)),
        camera,
        width,
        height,
        geometry,
        materials,
        objects,
        point_lights,
        spot_lights,
        directional_lights,
        warnings,
        environment,
        textures,
    })
}
