//! Loading Wavefront OBJ (also gzip-compressed) with its MTL libraries: our line validator
//! first (line-accurate errors, no panics), then tobj for the actual loading.

use std::collections::HashMap;
use std::io::Cursor;
use std::path::Path;

use crate::load::read_text;
use crate::material::from_tobj;
use crate::mtl_check::check_mtl;
use crate::obj_check::{check_obj, sanitize};
use crate::{AlphaMode, Geometry, Material, ObjectInfo, SceneError, Texture, Vec2, Vec3, Wrap};

/// Finds a material library by its `mtllib` name: (name for messages, text).
pub(crate) type MtlResolver<'a> = &'a dyn Fn(&str) -> Result<(String, String), SceneError>;

/// What an OBJ file holds: world geometry (material and object ids index the two vectors).
pub type ObjData = (Geometry, Vec<Material>, Vec<ObjectInfo>);

/// Load an `.obj` or `.obj.gz` file (gzip is recognised by its magic bytes); `mtllib`
/// paths resolve relative to the OBJ's folder. Its texture maps are not read (see
/// [`load_obj_textured`]).
pub fn load_obj(path: &Path) -> Result<ObjData, SceneError> {
    let ((geometry, mut materials, objects), _) = load_obj_maps(path)?;
    for m in &mut materials {
        m.kd_texture = None;
        m.normal_texture = None;
        m.emissive_texture = None;
    }
    Ok((geometry, materials, objects))
}

fn load_obj_maps(path: &Path) -> Result<(ObjData, Vec<MapNames>), SceneError> {
    let text = read_text(path)?;
    let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let name = path.display().to_string();
    let resolve = |lib: &str| -> Result<(String, String), SceneError> {
        let p = dir.join(lib);
        Ok((p.display().to_string(), read_text(&p)?))
    };
    parse_obj_maps(&name, &text, &resolve, &name)
}

/// [`load_obj`] with the materials' `map_Kd` and `map_Ke` (sRGB), `norm` / `map_Bump` /
/// `bump` (read as tangent-space normal maps, linear) and `map_d` (a cut-out mask, linear,
/// in the base texture's alpha) read from files beside the OBJ: the
/// materials refer to the returned textures. Texture coordinates follow OBJ's convention
/// (v up), turned into rayflow's (v down, row 0 at v = 0) when read.
pub(crate) fn load_obj_textured(path: &Path) -> Result<(ObjData, Vec<Texture>), SceneError> {
    let ((geometry, mut materials, objects), maps) = load_obj_maps(path)?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let file = path.display().to_string();
    let mut textures: Vec<Texture> = Vec::new();
    let mut loaded: Vec<(String, bool, u32)> = Vec::new();
    let mut get = |what: &str, mat: &str, name: &str, srgb: bool| -> Result<u32, SceneError> {
        if let Some(&(_, _, i)) = loaded.iter().find(|(n, s, _)| n == name && *s == srgb) {
            return Ok(i);
        }
        let p = dir.join(name);
        let bytes = std::fs::read(&p).map_err(|e| {
            SceneError::file(
                &file,
                format!(
                    "material '{mat}': {what} '{name}' cannot be read ({}): {e}",
                    p.display()
                ),
            )
        })?;
        let tex = Texture::decode(&p.display().to_string(), &bytes, srgb, [Wrap::Repeat; 2])
            .map_err(|e| {
                SceneError::file(
                    &file,
                    format!("material '{mat}': {what} '{name}' is not an image: {e}"),
                )
            })?;
        let i = textures.len() as u32;
        textures.push(tex);
        loaded.push((name.to_string(), srgb, i));
        Ok(i)
    };
    let mut masks: Vec<Option<u32>> = vec![None; materials.len()];
    for ((m, (kd, norm, ke, dissolve)), mask) in materials.iter_mut().zip(&maps).zip(&mut masks) {
        if let Some(n) = kd {
            m.kd_texture = Some(get("map_Kd", &m.name, n, true)?);
        }
        if let Some(n) = ke {
            m.emissive_texture = Some(get("map_Ke", &m.name, n, true)?);
        }
        if let Some(n) = norm {
            m.normal_texture = Some(get("normal map", &m.name, n, false)?);
        }
        if let Some(n) = dissolve {
            *mask = Some(get("map_d", &m.name, n, false)?);
        }
    }
    // A `map_d` goes into the alpha of the material's base texture (a white one where it
    // has no map_Kd), which is where the renderer reads opacity: the combined texture takes
    // the mask's slot (another slot where two materials share one mask).
    let cuts: Vec<(usize, u32, Texture)> = masks
        .iter()
        .enumerate()
        .filter_map(|(k, mask)| {
            let mask = (*mask)?;
            let base = materials[k].kd_texture.map(|i| &textures[i as usize]);
            Some((k, mask, with_alpha_mask(base, &textures[mask as usize])))
        })
        .collect();
    let mut taken: Vec<u32> = Vec::new();
    for (k, mask, cut) in cuts {
        let slot = if taken.contains(&mask) {
            textures.push(cut);
            textures.len() as u32 - 1
        } else {
            taken.push(mask);
            textures[mask as usize] = cut;
            mask
        };
        materials[k].kd_texture = Some(slot);
        materials[k].alpha_mode = AlphaMode::Mask(MAP_D_CUTOFF);
    }
    Ok(((geometry, materials, objects), textures))
}

/// A material's map file names: (diffuse, normal, emission, dissolve).
type MapNames = (
    Option<String>,
    Option<String>,
    Option<String>,
    Option<String>,
);

/// `map_d` cuts out where its value is below this (glTF's default `alphaCutoff`).
pub(crate) const MAP_D_CUTOFF: f32 = 0.5;

/// `base` (or white) with its alpha multiplied by `mask`'s value: the mask's alpha where it
/// has one that is not opaque everywhere, else its red channel (a grey image's value).
/// A mask of another size than `base` is read at `base`'s texel centres, nearest texel.
fn with_alpha_mask(base: Option<&Texture>, mask: &Texture) -> Texture {
    let use_alpha = mask.texels.iter().any(|t| t[3] < 1.0);
    let value = |x: u32, y: u32| {
        let t = mask.texels[(y * mask.width + x) as usize];
        if use_alpha {
            t[3]
        } else {
            t[0]
        }
    };
    let (w, h) = base.map_or((mask.width, mask.height), |b| (b.width, b.height));
    let texels = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let mx = ((x as u64 * mask.width as u64 + mask.width as u64 / 2) / w as u64) as u32;
            let my = ((y as u64 * mask.height as u64 + mask.height as u64 / 2) / h as u64) as u32;
            let v = value(mx.min(mask.width - 1), my.min(mask.height - 1));
            let t = base.map_or([1.0; 4], |b| b.texels[(y * w + x) as usize]);
            [t[0], t[1], t[2], t[3] * v]
        })
        .collect();
    Texture {
        source: format!(
            "{} with map_d {}",
            base.map_or("white", |b| b.source.as_str()),
            mask.source
        ),
        width: w,
        height: h,
        texels,
        wrap: base.map_or(mask.wrap, |b| b.wrap),
        transform: base.map_or(mask.transform, |b| b.transform),
        mips: Vec::new(),
    }
    .with_mips()
}

/// The file of a map statement's value: its last word (options such as `-bm 1` come first).
fn map_file(value: &Option<String>) -> Option<String> {
    value
        .as_deref()
        .and_then(|v| v.split_whitespace().last())
        .map(str::to_string)
}

/// Load OBJ text held in memory; `mtl_files` are (name as in `mtllib`, text) pairs.
/// `file_name` names the OBJ in error messages and in `ObjectInfo::source`.
pub fn load_obj_str(
    file_name: &str,
    obj: &str,
    mtl_files: &[(&str, &str)],
) -> Result<ObjData, SceneError> {
    let resolve = |lib: &str| -> Result<(String, String), SceneError> {
        match mtl_files.iter().find(|(n, _)| *n == lib) {
            Some((n, t)) => Ok((n.to_string(), t.to_string())),
            None => Err(SceneError::file(lib, "no such material library")),
        }
    };
    parse_obj(file_name, obj, &resolve, file_name)
}

pub(crate) fn parse_obj(
    file: &str,
    text: &str,
    resolve_mtl: MtlResolver<'_>,
    source: &str,
) -> Result<ObjData, SceneError> {
    Ok(parse_obj_maps(file, text, resolve_mtl, source)?.0)
}

fn parse_obj_maps(
    file: &str,
    text: &str,
    resolve_mtl: MtlResolver<'_>,
    source: &str,
) -> Result<(ObjData, Vec<MapNames>), SceneError> {
    let check = check_obj(file, text)?;

    // Material libraries: read and validated here, handed to tobj from memory.
    let mut libs: HashMap<String, String> = HashMap::new();
    for (line, lib) in &check.mtllibs {
        if libs.contains_key(lib) {
            continue;
        }
        let (lib_name, lib_text) = resolve_mtl(lib).map_err(|e| {
            SceneError::parse(
                file,
                *line,
                format!("cannot read material library '{lib}': {e}"),
            )
        })?;
        libs.insert(lib.clone(), check_mtl(&lib_name, &lib_text)?);
    }

    let sanitized;
    let obj_text = if check.needs_sanitize {
        sanitized = sanitize(text, &check);
        &sanitized
    } else {
        text
    };
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, mats) =
        tobj::load_obj_buf(
            &mut Cursor::new(obj_text.as_bytes()),
            &options,
            |p| match libs.get(p.to_string_lossy().as_ref()) {
                Some(t) => tobj::load_mtl_buf(&mut Cursor::new(t.as_bytes())),
                None => Err(tobj::LoadError::OpenFileFailed),
            },
        )
        .map_err(|e| SceneError::file(file, format!("tobj: {e}")))?;
    let tobj_materials = match mats {
        Ok(m) => m,
        Err(_) if check.mtllibs.is_empty() => Vec::new(),
        Err(e) => return Err(SceneError::file(file, format!("tobj: {e}"))),
    };

    let mut materials: Vec<Material> = tobj_materials.iter().map(from_tobj).collect();
    let mut maps: Vec<MapNames> = tobj_materials
        .iter()
        .map(|m| {
            let norm = m
                .unknown_param
                .get("norm")
                .cloned()
                .or_else(|| m.normal_texture.clone());
            let ke = m.unknown_param.get("map_Ke").cloned();
            (
                map_file(&m.diffuse_texture),
                map_file(&norm),
                map_file(&ke),
                map_file(&m.dissolve_texture),
            )
        })
        .collect();
    let mut default_material: Option<u32> = None;

    // Each tobj model is homogeneous: all its vertices have normals, or none has.
    let any_normals = models
        .iter()
        .any(|m| !m.mesh.normals.is_empty() && !m.mesh.indices.is_empty());
    let mut geometry = Geometry::default();
    let mut objects: Vec<ObjectInfo> = Vec::new();
    for model in &models {
        let mesh = &model.mesh;
        if mesh.indices.is_empty() {
            continue;
        }
        let material = match mesh.material_id {
            Some(id) if id < materials.len() => id as u32,
            _ => *default_material.get_or_insert_with(|| {
                materials.push(Material::default_grey());
                maps.push((None, None, None, None));
                (materials.len() - 1) as u32
            }),
        };
        // Consecutive models of one name (tobj splits an object per material) are one object.
        if objects.last().map(|o| o.name != model.name).unwrap_or(true) {
            objects.push(ObjectInfo {
                name: model.name.clone(),
                source: source.to_string(),
            });
        }
        let object = (objects.len() - 1) as u32;
        let positions: Vec<Vec3> = mesh
            .positions
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect();
        let normals: Vec<Vec3> = if mesh.normals.len() == mesh.positions.len() {
            mesh.normals
                .chunks_exact(3)
                .map(|c| Vec3::new(c[0], c[1], c[2]))
                .collect()
        } else {
            Vec::new()
        };
        let triangles: Vec<[u32; 3]> = mesh
            .indices
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let mut piece = Geometry::from_mesh(positions, normals, triangles, material, object);
        if mesh.texcoords.len() == 2 * piece.positions.len() {
            // OBJ's v runs up the image; rayflow's down from its first row.
            piece.uvs = mesh
                .texcoords
                .chunks_exact(2)
                .map(|c| Vec2::new(c[0], 1.0 - c[1]))
                .collect();
        }
        if any_normals && piece.normals.is_empty() {
            piece = piece.with_flat_normals();
        }
        geometry.append(piece, 0, 0);
    }
    geometry.repair_normals();
    if geometry.triangles.len() != check.triangles {
        return Err(SceneError::file(
            file,
            format!(
                "loaded {} triangles where the file has {} (internal error)",
                geometry.triangles.len(),
                check.triangles
            ),
        ));
    }
    Ok(((geometry, materials, objects), maps))
}
