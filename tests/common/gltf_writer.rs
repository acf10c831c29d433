//! A small glTF 2.0 writer for the tests: triangle meshes, nodes, materials, cameras and
//! punctual lights, written as `.gltf` + `.bin`, as `.gltf` with an embedded data URI, or as
//! `.glb`. The JSON is a `serde_json::Value`, so a test can break it before writing.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use serde_json::{json, Value};

#[derive(Default)]
pub struct GltfWriter {
    pub bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
    meshes: Vec<Value>,
    pub nodes: Vec<Value>,
    materials: Vec<Value>,
    cameras: Vec<Value>,
    lights: Vec<Value>,
    images: Vec<Value>,
    textures: Vec<Value>,
    samplers: Vec<Value>,
    roots: Vec<usize>,
    extensions: Vec<&'static str>,
}

impl GltfWriter {
    pub fn new() -> Self {
        Self::default()
    }

    fn push_bytes(&mut self, bytes: &[u8], target: u32) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.views.push(json!({
            "buffer": 0, "byteOffset": offset, "byteLength": bytes.len(), "target": target
        }));
        self.views.len() - 1
    }

    /// A VEC3 float accessor (with the min/max glTF asks of positions).
    pub fn vec3_accessor(&mut self, v: &[[f32; 3]]) -> usize {
        let bytes: Vec<u8> = v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.push_bytes(&bytes, 34962);
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in v {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        self.accessors.push(json!({
            "bufferView": view, "componentType": 5126, "count": v.len(), "type": "VEC3",
            "min": lo, "max": hi
        }));
        self.accessors.len() - 1
    }

    /// A VEC2 float accessor (texture coordinates).
    pub fn vec2_accessor(&mut self, v: &[[f32; 2]]) -> usize {
        let bytes: Vec<u8> = v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.push_bytes(&bytes, 34962);
        self.accessors.push(json!({
            "bufferView": view, "componentType": 5126, "count": v.len(), "type": "VEC2"
        }));
        self.accessors.len() - 1
    }

    /// A mesh of one triangle primitive with TEXCOORD_0.
    pub fn mesh_uv(
        &mut self,
        name: &str,
        positions: &[[f32; 3]],
        uvs: &[[f32; 2]],
        triangles: &[[u32; 3]],
        material: Option<usize>,
    ) -> usize {
        let m = self.mesh(name, positions, None, triangles, material);
        let uv = self.vec2_accessor(uvs);
        self.meshes[m]["primitives"][0]["attributes"]["TEXCOORD_0"] = json!(uv);
        m
    }

    /// Texture coordinates `uvs` as set `TEXCOORD_set` of mesh `m`'s primitive.
    pub fn add_uv_set(&mut self, m: usize, set: u32, uvs: &[[f32; 2]]) {
        let uv = self.vec2_accessor(uvs);
        self.meshes[m]["primitives"][0]["attributes"][format!("TEXCOORD_{set}")] = json!(uv);
    }

    /// Lists `name` in `extensionsUsed`.
    pub fn use_extension(&mut self, name: &'static str) {
        if !self.extensions.contains(&name) {
            self.extensions.push(name);
        }
    }

    /// A texture of image file `uri` with sampler wrap mode `wrap` (glTF's codes: 10497
    /// repeat, 33071 clamp, 33648 mirrored repeat) on both axes.
    pub fn texture(&mut self, uri: &str, wrap: u32) -> usize {
        self.images.push(json!({ "uri": uri }));
        self.samplers.push(json!({ "wrapS": wrap, "wrapT": wrap }));
        self.textures
            .push(json!({ "source": self.images.len() - 1, "sampler": self.samplers.len() - 1 }));
        self.textures.len() - 1
    }

    pub fn index_accessor(&mut self, indices: &[u32]) -> usize {
        let bytes: Vec<u8> = indices.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.push_bytes(&bytes, 34963);
        self.accessors.push(json!({
            "bufferView": view, "componentType": 5125, "count": indices.len(), "type": "SCALAR"
        }));
        self.accessors.len() - 1
    }

    /// A mesh of one triangle primitive.
    pub fn mesh(
        &mut self,
        name: &str,
        positions: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        triangles: &[[u32; 3]],
        material: Option<usize>,
    ) -> usize {
        let pos = self.vec3_accessor(positions);
        let idx: Vec<u32> = triangles.iter().flatten().copied().collect();
        let ind = self.index_accessor(&idx);
        let mut attributes = json!({ "POSITION": pos });
        if let Some(n) = normals {
            attributes["NORMAL"] = json!(self.vec3_accessor(n));
        }
        let mut prim = json!({ "attributes": attributes, "indices": ind, "mode": 4 });
        if let Some(m) = material {
            prim["material"] = json!(m);
        }
        self.meshes
            .push(json!({ "name": name, "primitives": [prim] }));
        self.meshes.len() - 1
    }

    pub fn material(&mut self, m: Value) -> usize {
        if m.pointer("/extensions/KHR_materials_emissive_strength")
            .is_some()
            && !self.extensions.contains(&"KHR_materials_emissive_strength")
        {
            self.extensions.push("KHR_materials_emissive_strength");
        }
        self.materials.push(m);
        self.materials.len() - 1
    }

    /// A node (raw JSON: name, mesh, camera, translation/rotation/scale or matrix,
    /// children); `root` puts it in the scene.
    pub fn node(&mut self, n: Value, root: bool) -> usize {
        self.nodes.push(n);
        let i = self.nodes.len() - 1;
        if root {
            self.roots.push(i);
        }
        i
    }

    pub fn camera(&mut self, name: &str, yfov: f32, aspect: Option<f32>) -> usize {
        let mut p = json!({ "yfov": yfov, "znear": 0.01 });
        if let Some(a) = aspect {
            p["aspectRatio"] = json!(a);
        }
        self.cameras
            .push(json!({ "name": name, "type": "perspective", "perspective": p }));
        self.cameras.len() - 1
    }

    /// A `KHR_lights_punctual` light (raw JSON: type, color, intensity, ...).
    pub fn light(&mut self, l: Value) -> usize {
        if !self.extensions.contains(&"KHR_lights_punctual") {
            self.extensions.push("KHR_lights_punctual");
        }
        self.lights.push(l);
        self.lights.len() - 1
    }

    /// The document; its one buffer has `uri` (None: the GLB chunk).
    pub fn json(&self, uri: Option<&str>) -> Value {
        let mut buffer = json!({ "byteLength": self.bin.len() });
        if let Some(u) = uri {
            buffer["uri"] = json!(u);
        }
        let mut doc = json!({
            "asset": { "version": "2.0", "generator": "rayflow tests" },
            "scene": 0,
            "scenes": [{ "nodes": self.roots }],
            "nodes": self.nodes,
            "meshes": self.meshes,
            "accessors": self.accessors,
            "bufferViews": self.views,
            "buffers": [buffer],
        });
        if !self.materials.is_empty() {
            doc["materials"] = json!(self.materials);
        }
        if !self.images.is_empty() {
            doc["images"] = json!(self.images);
            doc["textures"] = json!(self.textures);
            doc["samplers"] = json!(self.samplers);
        }
        if !self.cameras.is_empty() {
            doc["cameras"] = json!(self.cameras);
        }
        if !self.lights.is_empty() {
            doc["extensions"] = json!({ "KHR_lights_punctual": { "lights": self.lights } });
        }
        if !self.extensions.is_empty() {
            doc["extensionsUsed"] = json!(self.extensions);
        }
        doc
    }

    /// `name.gltf` beside `name.bin`.
    pub fn write_gltf(&self, dir: &Path, name: &str) -> PathBuf {
        let bin = format!("{name}.bin");
        std::fs::write(dir.join(&bin), &self.bin).unwrap();
        write_json(dir, &format!("{name}.gltf"), &self.json(Some(&bin)))
    }

    /// `name.gltf` with its buffer in a base64 data URI.
    pub fn write_embedded(&self, dir: &Path, name: &str) -> PathBuf {
        let uri = format!("data:application/octet-stream;base64,{}", base64(&self.bin));
        write_json(dir, &format!("{name}.gltf"), &self.json(Some(&uri)))
    }

    /// `name.glb`: the JSON chunk and the binary chunk.
    pub fn write_glb(&self, dir: &Path, name: &str) -> PathBuf {
        write_glb(dir, name, &self.json(None), &self.bin)
    }
}

pub fn write_json(dir: &Path, file: &str, doc: &Value) -> PathBuf {
    let p = dir.join(file);
    std::fs::write(&p, serde_json::to_string_pretty(doc).unwrap()).unwrap();
    p
}

pub fn write_glb(dir: &Path, name: &str, doc: &Value, bin: &[u8]) -> PathBuf {
    let mut j = serde_json::to_vec(doc).unwrap();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + b.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(b.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&b);
    let p = dir.join(format!("{name}.glb"));
    std::fs::write(&p, out).unwrap();
    p
}

fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// A unit cube centred on the origin, counter-clockwise seen from outside, 12 triangles.
pub fn cube() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let p: Vec<[f32; 3]> = (0..8)
        .map(|i| {
            [
                if i & 1 != 0 { 0.5 } else { -0.5 },
                if i & 2 != 0 { 0.5 } else { -0.5 },
                if i & 4 != 0 { 0.5 } else { -0.5 },
            ]
        })
        .collect();
    let t = vec![
        [0, 2, 3],
        [0, 3, 1], // -z
        [4, 5, 7],
        [4, 7, 6], // +z
        [0, 4, 6],
        [0, 6, 2], // -x
        [1, 3, 7],
        [1, 7, 5], // +x
        [0, 1, 5],
        [0, 5, 4], // -y
        [2, 6, 7],
        [2, 7, 3], // +y
    ];
    (p, t)
}

/// Positions and triangles as OBJ text (no normals, no material).
pub fn obj_text(p: &[[f32; 3]], t: &[[u32; 3]]) -> String {
    let mut s = String::new();
    for v in p {
        s += &format!("v {:?} {:?} {:?}\n", v[0], v[1], v[2]);
    }
    for f in t {
        s += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    s
}
