//! glTF 2.0 (`.gltf` with its buffers, and `.glb`): triangle meshes under the node
//! hierarchy, the first perspective camera (or a named one), `KHR_lights_punctual` point,
//! spot and directional lights and metallic-roughness materials mapped onto rayflow's [`Material`]
//! (docs/scenes.md gives the mapping).
//!
//! The `gltf` crate parses and validates the JSON; buffers and images are read here, and
//! every accessor is checked against its buffer view before it is read, so a missing file
//! or a short buffer is an error naming the file and the accessor, never a panic.
//! A mesh that several nodes place becomes instances of the two-level accel when every
//! placement is a translation, rotation and positive scale; otherwise it is flattened.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use glam::{Affine3A, Mat4};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;

use crate::camera::DEFAULT_FILM;
use crate::error::GltfProblem;
use crate::material::DEFAULT_IOR;
use crate::{
    AlphaMode, Camera, DirectionalLight, Geometry, Instance, Material, MaterialKind, MetalRough,
    ObjectInfo, PointLight, Pose, SceneError, SpotLight, Texture, UvTransform, Vec2, Vec3, Wrap,
};

/// Extensions whose meaning the loader honours.
const SUPPORTED_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_emissive_strength",
    "KHR_texture_transform",
];

/// GGX roughness (α = roughness²) below which a metal becomes a perfect mirror.
const MIRROR_ALPHA: f32 = 1e-3;

/// What a glTF file holds, in world space (after `root`).
pub(crate) struct GltfData {
    pub geometry: Geometry,
    pub materials: Vec<Material>,
    pub objects: Vec<ObjectInfo>,
    /// The chosen camera and the film it asks for (512 high, its aspect ratio if it has one).
    pub view: Option<(Camera, u32, u32)>,
    pub point_lights: Vec<PointLight>,
    pub spot_lights: Vec<SpotLight>,
    pub directional_lights: Vec<DirectionalLight>,
    /// What was approximated or ignored, one line each.
    pub warnings: Vec<String>,
    /// The textures the materials refer to.
    pub textures: Vec<Texture>,
}

pub(crate) fn is_gltf_path(path: &Path) -> bool {
    let n = path.to_string_lossy().to_ascii_lowercase();
    n.ends_with(".gltf") || n.ends_with(".glb")
}

/// Load a glTF file; every node's world transform is `root` times its own. `camera`
/// names the camera to use (the first perspective one by default).
pub(crate) fn load_gltf(
    path: &Path,
    root: Affine3A,
    camera: Option<&str>,
) -> Result<GltfData, SceneError> {
    let file = path.display().to_string();
    let fail = |what: GltfProblem| SceneError::Gltf {
        file: file.clone(),
        what,
    };
    let bytes = std::fs::read(path).map_err(|e| SceneError::io(path, e))?;
    let gltf =
        gltf::Gltf::from_slice(&bytes).map_err(|e| fail(GltfProblem::Parse(e.to_string())))?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let buffers = read_buffers(&gltf, dir).map_err(&fail)?;
    let images = read_images(&gltf, dir, &buffers).map_err(&fail)?;

    let mut warnings = Vec::new();
    let unsupported: BTreeSet<&str> = gltf
        .extensions_used()
        .filter(|e| !SUPPORTED_EXTENSIONS.contains(e))
        .collect();
    let required: Vec<&str> = gltf
        .extensions_required()
        .filter(|e| !SUPPORTED_EXTENSIONS.contains(e))
        .collect();
    if !required.is_empty() {
        return Err(fail(GltfProblem::Parse(format!(
            "requires unsupported extension(s) {}",
            required.join(", ")
        ))));
    }
    if !unsupported.is_empty() {
        warnings.push(format!(
            "{file}: unsupported extension(s) ignored: {}",
            unsupported.into_iter().collect::<Vec<_>>().join(", ")
        ));
    }

    let mut texture_set = TextureSet {
        images: &images,
        made: Vec::new(),
        textures: Vec::new(),
    };
    let MappedMaterials {
        mut materials,
        uv_sets,
        notes: material_notes,
    } = map_materials(&gltf, &mut texture_set).map_err(&fail)?;
    let textures = texture_set.textures;
    if !material_notes.is_empty() {
        warnings.push(format!(
            "{file}: materials approximated: {}",
            material_notes.into_iter().collect::<Vec<_>>().join("; ")
        ));
    }
    let default_material = materials.len() as u32;
    materials.push(Material::default_grey());

    // Every placed node with its world transform, in traversal order.
    let mut placed: Vec<(gltf::Node, Affine3A)> = Vec::new();
    let roots: Vec<gltf::Node> = match gltf.default_scene().or_else(|| gltf.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        // No scene: every node that is nobody's child is a root.
        None => {
            let mut child = vec![false; gltf.nodes().len()];
            for n in gltf.nodes() {
                for c in n.children() {
                    child[c.index()] = true;
                }
            }
            gltf.nodes().filter(|n| !child[n.index()]).collect()
        }
    };
    let mut stack: Vec<(gltf::Node, Affine3A, usize)> =
        roots.into_iter().rev().map(|n| (n, root, 0)).collect();
    while let Some((node, parent, depth)) = stack.pop() {
        // Validation rejects cycles only for scenes; a depth bound covers loose nodes.
        if depth > 1024 {
            return Err(fail(GltfProblem::Parse(format!(
                "node {} is more than 1024 levels deep (a cycle?)",
                node.index()
            ))));
        }
        let local = Mat4::from_cols_array_2d(&node.transform().matrix());
        let world = parent * Affine3A::from_mat4(local);
        if !world.is_finite() {
            return Err(fail(GltfProblem::Parse(format!(
                "node {} has a transform that is not finite",
                node_label(&node)
            ))));
        }
        for c in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((c, world, depth + 1));
        }
        placed.push((node, world));
    }

    let view = pick_camera(&gltf, &placed, camera).map_err(&fail)?;
    let lights = punctual_lights(&placed).map_err(&fail)?;

    // Meshes: each built once in its own space.
    let mut uses = vec![0usize; gltf.meshes().len()];
    for (node, _) in &placed {
        if let Some(m) = node.mesh() {
            uses[m.index()] += 1;
        }
    }
    let mut local_meshes: Vec<Option<Geometry>> = vec![None; gltf.meshes().len()];
    let mut objects: Vec<ObjectInfo> = Vec::new();
    let mut mesh_object: Vec<Option<u32>> = vec![None; gltf.meshes().len()];
    let mut instanced_mesh: Vec<Option<u32>> = vec![None; gltf.meshes().len()];
    let mut geometry = Geometry::default();
    for (node, world) in &placed {
        let Some(mesh) = node.mesh() else { continue };
        let mi = mesh.index();
        if local_meshes[mi].is_none() {
            let object = objects.len() as u32;
            objects.push(ObjectInfo {
                name: mesh
                    .name()
                    .map(str::to_string)
                    .unwrap_or_else(|| format!("mesh{mi}")),
                source: file.clone(),
            });
            mesh_object[mi] = Some(object);
            local_meshes[mi] = Some(
                mesh_geometry(&mesh, &buffers, default_material, &uv_sets, object)
                    .map_err(&fail)?,
            );
        }
        let local = local_meshes[mi].as_ref().expect("built above");
        if local.triangles.is_empty() {
            continue;
        }
        let pose = (uses[mi] > 1).then(|| pose_of(world)).flatten();
        match pose {
            Some(pose) if instanced_mesh[mi].is_some() || all_poses(&placed, mi) => {
                let mesh_id = *instanced_mesh[mi].get_or_insert_with(|| {
                    geometry.instancing.meshes.push(local.clone());
                    (geometry.instancing.meshes.len() - 1) as u32
                });
                let mut w = local.clone();
                w.transform(pose.matrix());
                let first_prim = geometry.triangles.len() as u32;
                geometry.append(w, 0, 0);
                geometry.instancing.instances.push(Instance {
                    name: node_label(node),
                    mesh: mesh_id,
                    first_prim,
                    open: pose,
                    close: pose,
                });
            }
            _ => {
                let mut w = local.clone();
                w.transform(*world);
                geometry.append(w, 0, 0);
            }
        }
    }
    if geometry.triangles.is_empty() {
        return Err(fail(GltfProblem::Parse(
            "the scene places no triangles".into(),
        )));
    }
    geometry.repair_normals();
    for m in &mut geometry.instancing.meshes {
        m.repair_normals();
    }
    Ok(GltfData {
        geometry,
        materials,
        objects,
        view,
        point_lights: lights.point,
        spot_lights: lights.spot,
        directional_lights: lights.directional,
        warnings,
        textures,
    })
}

fn node_label(node: &gltf::Node) -> String {
    match node.name() {
        Some(n) => format!("'{n}'"),
        None => format!("node{}", node.index()),
    }
}

/// Every placement of mesh `mi` is a pose (so the mesh can be instanced).
fn all_poses(placed: &[(gltf::Node, Affine3A)], mi: usize) -> bool {
    placed
        .iter()
        .filter(|(n, _)| n.mesh().is_some_and(|m| m.index() == mi))
        .all(|(_, w)| pose_of(w).is_some())
}

/// `m` as translation · rotation · positive scale, if it is one (no shear, no mirror).
fn pose_of(m: &Affine3A) -> Option<Pose> {
    let (scale, rotate, translate) = m.to_scale_rotation_translation();
    let pose = Pose {
        translate,
        rotate: rotate.normalize(),
        scale,
    };
    if !pose.is_finite() || !scale.cmpgt(Vec3::ZERO).all() {
        return None;
    }
    let back = pose.matrix();
    let tol = 1e-5
        * (1.0
            + m.matrix3
                .to_cols_array()
                .iter()
                .fold(0.0f32, |a, x| a.max(x.abs())));
    let same = back
        .matrix3
        .to_cols_array()
        .iter()
        .zip(m.matrix3.to_cols_array())
        .all(|(a, b)| (a - b).abs() <= tol);
    same.then_some(pose)
}

/// Buffer bytes by index: the GLB's BIN chunk, a data URI or a file beside the glTF.
fn read_buffers(gltf: &gltf::Gltf, dir: &Path) -> Result<Vec<Vec<u8>>, GltfProblem> {
    let mut out = Vec::new();
    for buffer in gltf.buffers() {
        let i = buffer.index();
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => {
                gltf.blob
                    .clone()
                    .ok_or_else(|| GltfProblem::MissingBuffer {
                        index: i,
                        uri: "(GLB binary chunk)".into(),
                        reason: "the file has no binary chunk".into(),
                    })?
            }
            gltf::buffer::Source::Uri(uri) => {
                read_uri(uri, dir).map_err(|reason| GltfProblem::MissingBuffer {
                    index: i,
                    uri: uri_label(uri),
                    reason,
                })?
            }
        };
        if data.len() < buffer.length() {
            return Err(GltfProblem::MissingBuffer {
                index: i,
                uri: match buffer.source() {
                    gltf::buffer::Source::Uri(u) => uri_label(u),
                    gltf::buffer::Source::Bin => "(GLB binary chunk)".into(),
                },
                reason: format!(
                    "holds {} bytes where byteLength is {}",
                    data.len(),
                    buffer.length()
                ),
            });
        }
        out.push(data);
    }
    Ok(out)
}

/// A URI for messages: data URIs shortened.
fn uri_label(uri: &str) -> String {
    if uri.starts_with("data:") {
        "(data URI)".into()
    } else {
        uri.to_string()
    }
}

/// The bytes of a data URI (base64) or of a relative file path (percent-decoded).
fn read_uri(uri: &str, dir: &Path) -> Result<Vec<u8>, String> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let Some((_, b64)) = rest.split_once(";base64,") else {
            return Err("data URI is not base64".into());
        };
        return decode_base64(b64).ok_or_else(|| "data URI holds invalid base64".into());
    }
    if uri.contains("://") {
        return Err("only relative file paths and data URIs are read".into());
    }
    let path: PathBuf = dir.join(percent_decode(uri));
    std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn decode_base64(s: &str) -> Option<Vec<u8>> {
    let val = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return None,
        } as u32)
    };
    let digits: Vec<u8> = s
        .bytes()
        .filter(|c| !c.is_ascii_whitespace())
        .take_while(|&c| c != b'=')
        .collect();
    let mut out = Vec::with_capacity(digits.len() * 3 / 4);
    for chunk in digits.chunks(4) {
        let mut acc = 0u32;
        for (k, &c) in chunk.iter().enumerate() {
            acc |= val(c)? << (18 - 6 * k);
        }
        let n = match chunk.len() {
            4 => 3,
            3 => 2,
            2 => 1,
            _ => return None,
        };
        out.extend_from_slice(&acc.to_be_bytes()[1..1 + n]);
    }
    Some(out)
}

/// Every image a texture refers to exists and is an image (its header decodes).
/// Every image's bytes, by index, after checking that each exists and is an image (its
/// header decodes); (name for messages, bytes).
fn read_images(
    gltf: &gltf::Gltf,
    dir: &Path,
    buffers: &[Vec<u8>],
) -> Result<Vec<(String, Vec<u8>)>, GltfProblem> {
    let mut out = Vec::new();
    for image in gltf.images() {
        let i = image.index();
        let (label, bytes) = match image.source() {
            gltf::image::Source::Uri { uri, .. } => {
                let bytes = read_uri(uri, dir).map_err(|reason| GltfProblem::MissingImage {
                    index: i,
                    uri: uri_label(uri),
                    reason,
                })?;
                (uri_label(uri), bytes)
            }
            gltf::image::Source::View { view, .. } => {
                let label = format!("(buffer view {})", view.index());
                let bytes = view_bytes(&view, buffers)
                    .ok_or_else(|| GltfProblem::MissingImage {
                        index: i,
                        uri: label.clone(),
                        reason: "the buffer view lies outside its buffer".into(),
                    })?
                    .to_vec();
                (label, bytes)
            }
        };
        let decoded = image::ImageReader::new(std::io::Cursor::new(&bytes))
            .with_guessed_format()
            .map_err(|e| e.to_string())
            .and_then(|r| {
                if r.format().is_none() {
                    return Err("not a PNG or JPEG image".to_string());
                }
                r.into_dimensions().map_err(|e| e.to_string())
            });
        if let Err(reason) = decoded {
            return Err(GltfProblem::NotAnImage {
                index: i,
                uri: label,
                reason,
            });
        }
        out.push((label, bytes));
    }
    Ok(out)
}

fn wrap_of(m: gltf::texture::WrappingMode) -> Wrap {
    match m {
        gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
        gltf::texture::WrappingMode::ClampToEdge => Wrap::Clamp,
        gltf::texture::WrappingMode::MirroredRepeat => Wrap::Mirror,
    }
}

/// A texture made from the glTF's: (texture index, sRGB, the uv transform's bits).
type TextureKey = (usize, bool, [u32; 6]);

/// The scene's textures, made on first use from the glTF's (texture index, sRGB, uv
/// transform).
struct TextureSet<'a> {
    images: &'a [(String, Vec<u8>)],
    made: Vec<(TextureKey, u32)>,
    textures: Vec<Texture>,
}

impl TextureSet<'_> {
    fn get(
        &mut self,
        t: &gltf::Texture,
        srgb: bool,
        transform: UvTransform,
    ) -> Result<u32, GltfProblem> {
        let [a, b] = transform.rows;
        let bits = [a[0], a[1], a[2], b[0], b[1], b[2]].map(f32::to_bits);
        let key = (t.index(), srgb, bits);
        if let Some(&(_, i)) = self.made.iter().find(|(k, _)| *k == key) {
            return Ok(i);
        }
        // The same image under another transform shares the decoded texels.
        let decoded = self
            .made
            .iter()
            .find(|((ti, s, _), _)| *ti == t.index() && *s == srgb)
            .map(|&(_, i)| i);
        let mut tex = match decoded {
            Some(i) => self.textures[i as usize].clone(),
            None => {
                let image = t.source().index();
                let (label, bytes) = &self.images[image];
                let sampler = t.sampler();
                let wrap = [wrap_of(sampler.wrap_s()), wrap_of(sampler.wrap_t())];
                Texture::decode(label, bytes, srgb, wrap).map_err(|reason| {
                    GltfProblem::NotAnImage {
                        index: image,
                        uri: label.clone(),
                        reason,
                    }
                })?
            }
        };
        tex.transform = transform;
        let i = self.textures.len() as u32;
        self.textures.push(tex);
        self.made.push((key, i));
        Ok(i)
    }
}

/// A texture reference's `KHR_texture_transform`, as (transform, texCoord override).
fn info_transform(info: &gltf::texture::Info) -> (UvTransform, Option<u32>) {
    match info.texture_transform() {
        Some(t) => (
            UvTransform::offset_rotation_scale(t.offset(), t.rotation(), t.scale()),
            t.tex_coord(),
        ),
        None => (UvTransform::IDENTITY, None),
    }
}

/// `KHR_texture_transform` read from an extension object the `gltf` crate leaves untyped
/// (the normal texture's); defaults as the extension gives them, a malformed field is an
/// error naming it.
fn json_transform(
    value: Option<&gltf::json::Value>,
    what: &str,
) -> Result<(UvTransform, Option<u32>), GltfProblem> {
    let Some(v) = value else {
        return Ok((UvTransform::IDENTITY, None));
    };
    let bad = |field: &str| {
        GltfProblem::Parse(format!(
            "{what}: KHR_texture_transform {field} is not what the extension allows"
        ))
    };
    let pair = |field: &str, default: [f32; 2]| -> Result<[f32; 2], GltfProblem> {
        match v.get(field) {
            None => Ok(default),
            Some(x) => match x.as_array().map(|a| a.as_slice()) {
                Some([a, b]) => match (a.as_f64(), b.as_f64()) {
                    (Some(a), Some(b)) => Ok([a as f32, b as f32]),
                    _ => Err(bad(field)),
                },
                _ => Err(bad(field)),
            },
        }
    };
    let offset = pair("offset", [0.0, 0.0])?;
    let scale = pair("scale", [1.0, 1.0])?;
    let rotation = match v.get("rotation") {
        None => 0.0,
        Some(x) => x.as_f64().ok_or_else(|| bad("rotation"))? as f32,
    };
    let tex_coord = match v.get("texCoord") {
        None => None,
        Some(x) => Some(
            x.as_u64()
                .and_then(|n| u32::try_from(n).ok())
                .ok_or_else(|| bad("texCoord"))?,
        ),
    };
    Ok((
        UvTransform::offset_rotation_scale(offset, rotation, scale),
        tex_coord,
    ))
}

fn view_bytes<'a>(view: &gltf::buffer::View, buffers: &'a [Vec<u8>]) -> Option<&'a [u8]> {
    let data = buffers.get(view.buffer().index())?;
    data.get(view.offset()..view.offset().checked_add(view.length())?)
}

/// The bytes an accessor reads lie inside its view and buffer, and its type is `want`.
fn check_accessor(
    acc: &gltf::Accessor,
    what: &str,
    want: &[(DataType, Dimensions)],
    buffers: &[Vec<u8>],
) -> Result<(), GltfProblem> {
    let bad = |reason: String| GltfProblem::Accessor {
        index: acc.index(),
        what: what.to_string(),
        reason,
    };
    if !want
        .iter()
        .any(|&(t, d)| t == acc.data_type() && d == acc.dimensions())
    {
        return Err(bad(format!(
            "has type {:?} {:?}, expected {}",
            acc.data_type(),
            acc.dimensions(),
            want.iter()
                .map(|(t, d)| format!("{t:?} {d:?}"))
                .collect::<Vec<_>>()
                .join(" or ")
        )));
    }
    if acc.sparse().is_some() {
        return Err(bad("is sparse (not supported)".into()));
    }
    if acc.count() == 0 {
        return Err(bad("has count 0".into()));
    }
    let Some(view) = acc.view() else {
        return Err(bad("has no buffer view".into()));
    };
    let size = acc.size();
    let stride = view.stride().unwrap_or(size);
    if stride < size {
        return Err(bad(format!(
            "buffer view {} has byteStride {stride} below the element size {size}",
            view.index()
        )));
    }
    let end = acc.offset() as u64 + stride as u64 * (acc.count() as u64 - 1) + size as u64;
    if end > view.length() as u64 {
        return Err(bad(format!(
            "reads bytes up to {end} of buffer view {}, which holds {}",
            view.index(),
            view.length()
        )));
    }
    let buffer_len = buffers.get(view.buffer().index()).map_or(0, Vec::len);
    if view.offset() as u64 + view.length() as u64 > buffer_len as u64 {
        return Err(bad(format!(
            "buffer view {} ends at byte {} of buffer {}, which holds {}",
            view.index(),
            view.offset() + view.length(),
            view.buffer().index(),
            buffer_len
        )));
    }
    Ok(())
}

/// One glTF mesh in its own space: its primitives' triangles, per-triangle materials.
/// The mesh's primitives; each reads the `TEXCOORD_n` set its material's textures name
/// (`uv_sets`, per material; 0 without a material).
fn mesh_geometry(
    mesh: &gltf::Mesh,
    buffers: &[Vec<u8>],
    default_material: u32,
    uv_sets: &[u32],
    object: u32,
) -> Result<Geometry, GltfProblem> {
    let mesh_label = match mesh.name() {
        Some(n) => format!("mesh '{n}'"),
        None => format!("mesh {}", mesh.index()),
    };
    let mut geometry = Geometry::default();
    for prim in mesh.primitives() {
        let what = |s: &str| format!("{s} of {mesh_label} primitive {}", prim.index());
        if prim.mode() != Mode::Triangles {
            return Err(GltfProblem::NotTriangles {
                mesh: mesh_label.clone(),
                primitive: prim.index(),
                mode: format!("{:?}", prim.mode()),
            });
        }
        let Some(pos_acc) = prim.get(&gltf::Semantic::Positions) else {
            return Err(GltfProblem::Parse(format!(
                "{} is missing",
                what("POSITION")
            )));
        };
        let f3 = [(DataType::F32, Dimensions::Vec3)];
        check_accessor(&pos_acc, &what("POSITION"), &f3, buffers)?;
        let get = |b: gltf::Buffer| buffers.get(b.index()).map(Vec::as_slice);
        let reader = prim.reader(get);
        let positions: Vec<Vec3> = reader
            .read_positions()
            .ok_or_else(|| GltfProblem::Parse(format!("{} is unreadable", what("POSITION"))))?
            .map(Vec3::from_array)
            .collect();
        let normals: Vec<Vec3> = match prim.get(&gltf::Semantic::Normals) {
            Some(acc) => {
                check_accessor(&acc, &what("NORMAL"), &f3, buffers)?;
                if acc.count() != positions.len() {
                    return Err(GltfProblem::Accessor {
                        index: acc.index(),
                        what: what("NORMAL"),
                        reason: format!(
                            "has {} elements where POSITION has {}",
                            acc.count(),
                            positions.len()
                        ),
                    });
                }
                reader
                    .read_normals()
                    .ok_or_else(|| GltfProblem::Parse(format!("{} is unreadable", what("NORMAL"))))?
                    .map(Vec3::from_array)
                    .collect()
            }
            None => Vec::new(),
        };
        let uv_set = prim
            .material()
            .index()
            .and_then(|i| uv_sets.get(i).copied())
            .unwrap_or(0);
        let uv_name = format!("TEXCOORD_{uv_set}");
        let uvs: Vec<Vec2> = match prim.get(&gltf::Semantic::TexCoords(uv_set)) {
            Some(acc) => {
                let kinds = [
                    (DataType::F32, Dimensions::Vec2),
                    (DataType::U8, Dimensions::Vec2),
                    (DataType::U16, Dimensions::Vec2),
                ];
                check_accessor(&acc, &what(&uv_name), &kinds, buffers)?;
                if acc.count() != positions.len() {
                    return Err(GltfProblem::Accessor {
                        index: acc.index(),
                        what: what(&uv_name),
                        reason: format!(
                            "has {} elements where POSITION has {}",
                            acc.count(),
                            positions.len()
                        ),
                    });
                }
                reader
                    .read_tex_coords(uv_set)
                    .ok_or_else(|| GltfProblem::Parse(format!("{} is unreadable", what(&uv_name))))?
                    .into_f32()
                    .map(Vec2::from_array)
                    .collect()
            }
            None => Vec::new(),
        };
        let indices: Vec<u32> = match prim.indices() {
            Some(acc) => {
                let scalar = [
                    (DataType::U8, Dimensions::Scalar),
                    (DataType::U16, Dimensions::Scalar),
                    (DataType::U32, Dimensions::Scalar),
                ];
                check_accessor(&acc, &what("indices"), &scalar, buffers)?;
                let idx: Vec<u32> = reader
                    .read_indices()
                    .ok_or_else(|| {
                        GltfProblem::Parse(format!("{} is unreadable", what("indices")))
                    })?
                    .into_u32()
                    .collect();
                if let Some((k, &v)) = idx
                    .iter()
                    .enumerate()
                    .find(|(_, &v)| v as usize >= positions.len())
                {
                    return Err(GltfProblem::Accessor {
                        index: acc.index(),
                        what: what("indices"),
                        reason: format!(
                            "index {k} is {v}, out of range ({} vertices)",
                            positions.len()
                        ),
                    });
                }
                idx
            }
            None => (0..positions.len() as u32).collect(),
        };
        if !indices.len().is_multiple_of(3) {
            return Err(GltfProblem::Parse(format!(
                "{} holds {} indices, not a multiple of 3",
                what("triangles"),
                indices.len()
            )));
        }
        if positions.iter().any(|p| !p.is_finite()) {
            return Err(GltfProblem::Parse(format!(
                "{} holds a non-finite value",
                what("POSITION")
            )));
        }
        let triangles: Vec<[u32; 3]> = indices
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let material = prim
            .material()
            .index()
            .map_or(default_material, |i| i as u32);
        let mut piece = Geometry::from_mesh(positions, normals, triangles, material, object);
        piece.uvs = uvs;
        geometry.append(piece, 0, 0);
    }
    Ok(geometry)
}

/// The glTF materials mapped onto rayflow's.
struct MappedMaterials {
    /// In the glTF's order.
    materials: Vec<Material>,
    /// Per material, the `TEXCOORD_n` set its textures read.
    uv_sets: Vec<u32>,
    /// A note per kind of approximation made.
    notes: BTreeSet<String>,
}

fn map_materials(
    gltf: &gltf::Gltf,
    textures: &mut TextureSet,
) -> Result<MappedMaterials, GltfProblem> {
    let mut notes = BTreeSet::new();
    let mut out = Vec::new();
    let mut uv_sets = Vec::new();
    for m in gltf.materials() {
        let name = m
            .name()
            .map(str::to_string)
            .unwrap_or_else(|| format!("material{}", m.index().unwrap_or(0)));
        let pbr = m.pbr_metallic_roughness();
        let [r, g, b, opacity] = pbr.base_color_factor();
        let base = Vec3::new(r, g, b);
        let metallic = pbr.metallic_factor().clamp(0.0, 1.0);
        let roughness = pbr.roughness_factor().clamp(0.0, 1.0);
        let ke = Vec3::from_array(m.emissive_factor()) * m.emissive_strength().unwrap_or(1.0);
        // Every texture of the material with the coordinate set it reads: the primitive's
        // texture coordinates are one set, so the first texture's set is the material's.
        let mut sets: Vec<(&str, u32)> = Vec::new();
        let mut texture = |slot: &'static str,
                           t: gltf::Texture,
                           tex_coord: u32,
                           (transform, tex_coord_override): (UvTransform, Option<u32>),
                           srgb: bool|
         -> Result<u32, GltfProblem> {
            if !transform.rows.iter().flatten().all(|x| x.is_finite()) {
                return Err(GltfProblem::Parse(format!(
                    "material '{name}': the {slot} KHR_texture_transform is not finite"
                )));
            }
            sets.push((slot, tex_coord_override.unwrap_or(tex_coord)));
            textures.get(&t, srgb, transform)
        };
        let base_texture = pbr
            .base_color_texture()
            .map(|i| {
                texture(
                    "baseColorTexture",
                    i.texture(),
                    i.tex_coord(),
                    info_transform(&i),
                    true,
                )
            })
            .transpose()?;
        let normal_texture = match m.normal_texture() {
            Some(nt) => {
                if nt.scale() != 1.0 {
                    notes.insert("normalTexture scale is taken as 1".into());
                }
                let transform = json_transform(
                    nt.extension_value("KHR_texture_transform"),
                    &format!("material '{name}' normalTexture"),
                )?;
                Some(texture(
                    "normalTexture",
                    nt.texture(),
                    nt.tex_coord(),
                    transform,
                    false,
                )?)
            }
            None => None,
        };
        let emissive_texture = m
            .emissive_texture()
            .map(|i| {
                texture(
                    "emissiveTexture",
                    i.texture(),
                    i.tex_coord(),
                    info_transform(&i),
                    true,
                )
            })
            .transpose()?;
        let metal_rough_texture = pbr
            .metallic_roughness_texture()
            .map(|i| {
                texture(
                    "metallicRoughnessTexture",
                    i.texture(),
                    i.tex_coord(),
                    info_transform(&i),
                    false,
                )
            })
            .transpose()?;
        let uv_set = sets.first().map_or(0, |&(_, set)| set);
        if let Some((slot, set)) = sets.iter().find(|&&(_, set)| set != uv_set) {
            notes.insert(format!(
                "a material's textures read one TEXCOORD set (material '{name}': {slot} asks for TEXCOORD_{set}, {} for TEXCOORD_{uv_set})",
                sets[0].0
            ));
        }
        uv_sets.push(uv_set);
        if base_texture.is_some() && metallic > 0.0 {
            notes.insert(
                "the specular colour of metals takes baseColorFactor, not baseColorTexture".into(),
            );
        }
        if m.occlusion_texture().is_some() {
            notes.insert("occlusionTexture ignored".into());
        }
        let alpha = roughness * roughness;
        let material = if metal_rough_texture.is_some() {
            // The texture decides the lobes per hit: glossy everywhere (what the factors
            // give where the texel is 1), the same mapping as the glossy case below.
            notes.insert(
                "the specular lobe is GGX with F0 = mix(0.04, base, metallic) at every angle (no Fresnel), added to the diffuse base·(1-metallic)"
                    .into(),
            );
            glossy(name, base, metallic, alpha)
        } else if metallic == 0.0 && roughness >= 1.0 {
            notes.insert("rough dielectrics (metallic 0, roughness 1) are Lambertian: their 4% specular is dropped".into());
            Material::diffuse(name, base)
        } else if metallic >= 1.0 && alpha < MIRROR_ALPHA {
            Material::new(
                name,
                MaterialKind::Mirror,
                Vec3::ZERO,
                base,
                0.0,
                Vec3::ZERO,
                DEFAULT_IOR,
            )
        } else {
            notes.insert(
                "the specular lobe is GGX with F0 = mix(0.04, base, metallic) at every angle (no Fresnel), added to the diffuse base·(1-metallic)"
                    .into(),
            );
            glossy(name, base, metallic, alpha)
        };
        let mut material = material;
        material.ke = ke;
        if material.kind != MaterialKind::Mirror {
            material.kd_texture = base_texture;
        }
        material.normal_texture = normal_texture;
        material.emissive_texture = emissive_texture;
        material.metal_rough = metal_rough_texture.map(|texture| MetalRough {
            texture,
            base,
            metallic,
            roughness,
        });
        material.opacity = opacity.clamp(0.0, 1.0);
        material.alpha_mode = match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Mask => AlphaMode::Mask(m.alpha_cutoff().unwrap_or(0.5)),
            gltf::material::AlphaMode::Blend => {
                notes
                    .insert("alphaMode BLEND is a stochastic cut-out (no ordered blending)".into());
                AlphaMode::Blend
            }
        };
        out.push(material);
    }
    Ok(MappedMaterials {
        materials: out,
        uv_sets,
        notes,
    })
}

/// The glossy mapping of base colour `base`, metallic `metallic` and GGX α `alpha`: kd =
/// base·(1 − m), ks = mix(0.04, base, m), α at least [`MIRROR_ALPHA`].
fn glossy(name: String, base: Vec3, metallic: f32, alpha: f32) -> Material {
    let alpha = alpha.max(MIRROR_ALPHA);
    // Material::new derives α from the Phong exponent: invert α = sqrt(2/(ns+2)).
    let ns = (2.0 / (alpha * alpha) - 2.0).max(0.0);
    Material::new(
        name,
        MaterialKind::Glossy,
        base * (1.0 - metallic),
        Vec3::splat(0.04).lerp(base, metallic),
        ns,
        Vec3::ZERO,
        DEFAULT_IOR,
    )
}

/// The camera `name` asks for, else the first perspective camera in node order.
fn pick_camera(
    gltf: &gltf::Gltf,
    placed: &[(gltf::Node, Affine3A)],
    name: Option<&str>,
) -> Result<Option<(Camera, u32, u32)>, GltfProblem> {
    let perspective = |c: &gltf::Camera| match c.projection() {
        gltf::camera::Projection::Perspective(p) => Some((p.yfov(), p.aspect_ratio())),
        gltf::camera::Projection::Orthographic(_) => None,
    };
    let found = placed.iter().find_map(|(node, world)| {
        let cam = node.camera()?;
        if let Some(want) = name {
            if cam.name() != Some(want) && node.name() != Some(want) {
                return None;
            }
        }
        Some((
            perspective(&cam),
            *world,
            cam.name().unwrap_or("").to_string(),
        ))
    });
    let Some((proj, world, cam_name)) = found else {
        if let Some(want) = name {
            let names: Vec<String> = gltf
                .cameras()
                .map(|c| c.name().unwrap_or("(unnamed)").to_string())
                .collect();
            return Err(GltfProblem::Parse(format!(
                "no placed camera is named '{want}' (cameras: {})",
                if names.is_empty() {
                    "none".into()
                } else {
                    names.join(", ")
                }
            )));
        }
        return Ok(None);
    };
    let Some((yfov, aspect)) = proj else {
        return Err(GltfProblem::Parse(format!(
            "camera '{cam_name}' is orthographic (only perspective cameras are supported)"
        )));
    };
    let eye = world.transform_point3(Vec3::ZERO);
    let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
    let up = world.transform_vector3(Vec3::Y).normalize_or_zero();
    if forward == Vec3::ZERO || up == Vec3::ZERO {
        return Err(GltfProblem::Parse(format!(
            "camera '{cam_name}' has a degenerate transform"
        )));
    }
    let camera = Camera::look_at(eye, eye + forward, up, yfov.to_degrees());
    let height = DEFAULT_FILM.1;
    let width = match aspect {
        Some(a) if a.is_finite() && a > 0.0 => ((height as f32 * a).round() as u32).max(1),
        _ => DEFAULT_FILM.0,
    };
    Ok(Some((camera, width, height)))
}

/// The `KHR_lights_punctual` lights placed by the nodes.
#[derive(Default)]
struct PunctualLights {
    point: Vec<PointLight>,
    spot: Vec<SpotLight>,
    directional: Vec<DirectionalLight>,
}

/// `KHR_lights_punctual` lights at their nodes: a light at the node's origin, spot and
/// directional lights shining along its −z. glTF gives candela (lm/sr) and lux (lm/m²);
/// rayflow's intensity (W/sr) and irradiance (W/m²) per channel take the same numbers,
/// times the light's colour. A negative intensity, spot cone angles out of order or range,
/// or a transform that maps −z to nothing are errors naming the light.
fn punctual_lights(placed: &[(gltf::Node, Affine3A)]) -> Result<PunctualLights, GltfProblem> {
    use gltf::khr_lights_punctual::Kind;
    let mut lights = PunctualLights::default();
    for (node, world) in placed {
        let Some(light) = node.light() else { continue };
        let at = match node.name() {
            Some(n) => format!("node '{n}'"),
            None => format!("node {}", node.index()),
        };
        let label = match light.name() {
            Some(n) => format!("'{n}' (light {}, {at})", light.index()),
            None => format!("{} ({at})", light.index()),
        };
        let bad = |reason: String| GltfProblem::Light {
            light: label.clone(),
            reason,
        };
        let intensity = light.intensity();
        if !(intensity.is_finite() && intensity >= 0.0) {
            return Err(bad(format!(
                "intensity {intensity} must be finite and >= 0"
            )));
        }
        let color = Vec3::from_array(light.color());
        if !(color.is_finite() && color.min_element() >= 0.0) {
            return Err(bad(format!(
                "color [{}, {}, {}] must be finite and >= 0",
                color.x, color.y, color.z
            )));
        }
        let position = world.transform_point3(Vec3::ZERO);
        // Scale does not shape the cone (the spec): only the axis's direction counts.
        let direction = || {
            world
                .transform_vector3(-Vec3::Z)
                .try_normalize()
                .ok_or_else(|| bad("the node's transform maps −z to zero: no direction".into()))
        };
        match light.kind() {
            Kind::Point => lights.point.push(PointLight {
                position,
                intensity: color * intensity,
            }),
            Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => {
                crate::validate::spot_cone(inner_cone_angle, outer_cone_angle).map_err(|why| {
                    bad(format!(
                        "spot.innerConeAngle {inner_cone_angle}, outerConeAngle \
                         {outer_cone_angle}: {why}"
                    ))
                })?;
                lights.spot.push(SpotLight {
                    position,
                    direction: direction()?,
                    intensity: color * intensity,
                    inner_angle: inner_cone_angle,
                    outer_angle: outer_cone_angle,
                });
            }
            Kind::Directional => lights.directional.push(DirectionalLight {
                direction: direction()?,
                irradiance: color * intensity,
            }),
        }
    }
    Ok(lights)
}
