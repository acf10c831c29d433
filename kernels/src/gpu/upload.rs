//! SceneResources on the GPU: the tables (built on the CPU, testable without a device) and
//! their upload into bind group 1 as declared in scene.wgsl.

use std::borrow::Cow;

use crate::config::SamplerKind;
use glam::Vec3;
use rayflow_pipeline::gpu::{layout_entries, BindKind, GpuContext, GpuError, GpuResourceSet};
use rayflow_scenes::{AlphaMode, MaterialKind, Scene, Wrap};

use super::pages::{self, PagePlan};
use super::types::*;
use crate::accels::{Accel, GpuWalk};
use crate::config::LightSamplerKind;
use crate::light_bvh::LightNode;
use crate::lights::{LightRef, LightSampler, NOT_A_LIGHT};
use crate::resources::SceneResources;

/// Everything bind group 1 holds. The accel layout's tables borrow the accel's own arrays
/// where the layout is the accel's (a BVH2 walked with a stack), and the scene's triangles are
/// made page by page into the upload, so the host holds no second copy of the largest tables.
pub struct SceneTables<'a> {
    /// The accel's GPU walk, which the tables are laid out for.
    pub walk: &'static GpuWalk,
    pub scene: GpuScene,
    pub sobol: Vec<[u32; 4]>,
    /// The layout's node words (`bvh_nodes`): Bvh2Node as two vec4s (stack, stackless),
    /// CwBvhNode as five (cwbvh).
    pub nodes: Cow<'a, [[u32; 4]]>,
    /// Stack entries the layout's walk needs for this tree (its depth; 1 when stackless).
    pub walk_stack: u32,
    pub tris: Cow<'a, [TriVerts]>,
    /// The generated `two_level_layout` module of a scene with instances (its accel is a
    /// two-level structure, walked by two_level.wgsl); None for a flat accel.
    pub two_level_layout: Option<String>,
    /// The scene's triangles (`triangles`), made on demand ([`SceneTables::triangle`]).
    triangles: SceneTriangles<'a>,
    pub materials: Vec<GpuMaterial>,
    pub lights: Vec<GpuLight>,
    /// Words of the environment map at the end of `nodes` (0 without a map).
    pub env_words: usize,
    /// Words of the textures and the triangles' texture coordinates after the map's (0
    /// without a textured material).
    pub texture_words: usize,
    scene_name: &'a str,
}

/// What a [`GpuTriangle`] is made of: the geometry and the light sampler's per-triangle
/// tables (light index, area) with the lights' power pmf and BVH bit trails.
struct SceneTriangles<'a> {
    geometry: &'a rayflow_scenes::Geometry,
    tri_light: &'a [u32],
    tri_area: &'a [f32],
    light_pmf: &'a [f32],
    light_trails: Option<&'a [u32]>,
}

impl SceneTriangles<'_> {
    fn len(&self) -> usize {
        self.geometry.triangles.len()
    }

    fn get(&self, i: usize) -> GpuTriangle {
        let g = self.geometry;
        let t = g.triangles[i];
        let p = |k: usize| g.positions[t[k] as usize].to_array();
        let n = |k: usize| {
            if g.normals.is_empty() {
                [0.0; 3]
            } else {
                g.normals[t[k] as usize].to_array()
            }
        };
        let light = self.tri_light[i];
        let (light_pmf, light_trail) = if light == NOT_A_LIGHT {
            (0.0, 0)
        } else {
            (
                self.light_pmf[light as usize],
                self.light_trails.map_or(0, |tr| tr[light as usize]),
            )
        };
        GpuTriangle {
            p0: p(0),
            p1: p(1),
            p2: p(2),
            n0: n(0),
            n1: n(1),
            n2: n(2),
            material: g.tri_material[i],
            light_pmf,
            area: self.tri_area[i],
            light_trail,
            ..Default::default()
        }
    }
}

/// sobol_burley's direction vectors, bit-reversed, laid out as its REV_VECTORS:
/// `table[(dim / 4) * 16 + k][dim % 4]`. Read back through `parts::sobol_rev` with a single
/// index bit set (bit 31 - k selects vector k), so the table is the crate's own.
pub fn sobol_table() -> Vec<[u32; 4]> {
    let dims = sobol_burley::NUM_DIMENSIONS;
    let mut t = vec![[0u32; 4]; (dims as usize / 4) * 16];
    for d in 0..dims {
        for k in 0..16u32 {
            t[(d as usize / 4) * 16 + k as usize][d as usize % 4] =
                sobol_burley::parts::sobol_rev(1u32 << (31 - k), d);
        }
    }
    t
}

/// The light records of bind group 1, encoded from the CPU's [`LightSampler`] (one builder
/// for both): the lights, then the BVH's interior nodes, as lights.wgsl reads them; with
/// the sampler's code ([`LIGHT_SAMPLER_POWER`] or [`LIGHT_SAMPLER_BVH`]) and the BVH's root.
/// The directional lights are the last lights, which the BVH does not hold, so its interior
/// records (and their child links) sit after them, shifted by their count.
/// Each triangle's pmf, area and bit trail go into its [`GpuTriangle`].
pub fn light_records(scene: &Scene, sampler: &LightSampler) -> (Vec<GpuLight>, u32, u32) {
    let (cdf, pmf) = sampler.power_cdf();
    let bvh = sampler.bvh();
    let (first_directional, _) = sampler.directional();
    let shift = sampler.len() as u32 - first_directional;
    let node = |k: usize| {
        bvh.filter(|_| k < first_directional as usize)
            .map(|b| b.nodes[k])
    };
    let record_of = |n: u32| if n >= first_directional { n + shift } else { n };
    let mut records: Vec<GpuLight> = sampler
        .lights()
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let mut r = node(k).map(node_record).unwrap_or_default();
            r.cdf = cdf[k];
            r.pmf = pmf[k];
            match *l {
                LightRef::Triangle(t) => {
                    r.kind = LIGHT_TRIANGLE;
                    r.index = t;
                }
                LightRef::Point(i) => {
                    let pl = &scene.point_lights[i as usize];
                    r.kind = LIGHT_POINT;
                    r.index = i;
                    r.center = pl.position.to_array();
                    r.intensity = pl.intensity.to_array();
                }
                LightRef::Spot(i) => {
                    let sl = &scene.spot_lights[i as usize];
                    r.kind = LIGHT_SPOT;
                    r.index = i;
                    r.center = sl.position.to_array();
                    r.axis = sl.direction.to_array();
                    r.intensity = sl.intensity.to_array();
                    r.cos_outer = sl.outer_angle.cos();
                    r.cos_inner = sl.inner_angle.cos();
                }
                LightRef::Directional(i) => {
                    let dl = &scene.directional_lights[i as usize];
                    r.kind = LIGHT_DIRECTIONAL;
                    r.index = i;
                    r.axis = dl.direction.to_array();
                    r.intensity = dl.irradiance.to_array();
                }
            }
            r
        })
        .collect();
    if let Some(b) = bvh {
        records.extend(
            b.nodes[first_directional as usize..]
                .iter()
                .map(|n| GpuLight {
                    kind: LIGHT_NODE,
                    index: record_of(n.children[0]),
                    second: record_of(n.children[1]),
                    ..node_record(*n)
                }),
        );
    }
    let code = match sampler.kind() {
        LightSamplerKind::Power => LIGHT_SAMPLER_POWER,
        LightSamplerKind::Bvh => LIGHT_SAMPLER_BVH,
    };
    (
        records,
        code,
        bvh.filter(|b| b.num_lights() > 0)
            .map_or(0, |b| record_of(b.root)),
    )
}

/// The words texture.wgsl reads from word `base` on, where the triangles' texture
/// coordinates start among them, and per material the offset from `base` of its texture
/// record (0: none); nothing for a scene without a textured material.
///
/// From `base`: three words per texture (width, height, wrap u | wrap v << 4, first texel
/// word; the uv transform's first row and ½ log2(texels × the transform's area scale), the
/// level of detail's texture term; its second row and the mip levels uploaded), then two
/// words per material with an emissive or metallic-roughness texture (emissive texture + 1,
/// metallic-roughness texture + 1, metallic and roughness factor bits; base colour factor
/// bits and 0), then the texels (level 0, then with `mips` the rest of the chain, finest
/// first), then two words per triangle of texture coordinates.
fn texture_words(scene: &Scene, base: u32, mips: bool) -> (Vec<[u32; 4]>, u32, Vec<u32>) {
    let mut records = vec![0u32; scene.materials.len()];
    if !scene
        .materials
        .iter()
        .any(|m| m.textures().next().is_some())
    {
        return (Vec::new(), 0, records);
    }
    let wrap_code = |w: Wrap| match w {
        Wrap::Repeat => 0u32,
        Wrap::Clamp => 1,
        Wrap::Mirror => 2,
    };
    let f = f32::to_bits;
    let levels = |t: &rayflow_scenes::Texture| if mips { t.levels() } else { 1 };
    let texels: usize = scene
        .textures
        .iter()
        .map(|t| (0..levels(t)).map(|k| t.level(k).2.len()).sum::<usize>())
        .sum();
    let g = &scene.geometry;
    let mut words = Vec::with_capacity(
        3 * scene.textures.len() + 2 * scene.materials.len() + texels + 2 * g.triangles.len(),
    );
    let n_records = scene
        .materials
        .iter()
        .filter(|m| m.emissive_texture.is_some() || m.metal_rough.is_some())
        .count();
    let mut texel_base = base + 3 * scene.textures.len() as u32 + 2 * n_records as u32;
    for t in &scene.textures {
        let [r0, r1] = t.transform.rows;
        words.push([
            t.width,
            t.height,
            wrap_code(t.wrap[0]) | wrap_code(t.wrap[1]) << 4,
            texel_base,
        ]);
        let lod_term = crate::texture::level_of_detail_term(t);
        words.push([f(r0[0]), f(r0[1]), f(r0[2]), f(lod_term)]);
        words.push([f(r1[0]), f(r1[1]), f(r1[2]), levels(t)]);
        texel_base += (0..levels(t))
            .map(|k| t.level(k).2.len() as u32)
            .sum::<u32>();
    }
    for (m, record) in scene.materials.iter().zip(&mut records) {
        if m.emissive_texture.is_none() && m.metal_rough.is_none() {
            continue;
        }
        *record = words.len() as u32;
        let plus_one = |t: Option<u32>| t.map_or(0, |t| t + 1);
        let mr = m.metal_rough;
        let (metallic, roughness, factor) = mr.map_or((0.0, 0.0, Vec3::ZERO), |mr| {
            (mr.metallic, mr.roughness, mr.base)
        });
        words.push([
            plus_one(m.emissive_texture),
            plus_one(mr.map(|mr| mr.texture)),
            f(metallic),
            f(roughness),
        ]);
        words.push([f(factor.x), f(factor.y), f(factor.z), 0]);
    }
    for t in &scene.textures {
        for k in 0..levels(t) {
            words.extend(t.level(k).2.iter().map(|c| c.map(f32::to_bits)));
        }
    }
    let uv_base = base + words.len() as u32;
    let bits = |v: rayflow_scenes::Vec2| [v.x.to_bits(), v.y.to_bits()];
    for tri in &g.triangles {
        let [a, b, c] = if g.uvs.is_empty() {
            [rayflow_scenes::Vec2::ZERO; 3]
        } else {
            tri.map(|k| g.uvs[k as usize])
        };
        let (a, b, c) = (bits(a), bits(b), bits(c));
        words.push([a[0], a[1], b[0], b[1]]);
        words.push([c[0], c[1], 0, 0]);
    }
    (words, uv_base, records)
}

/// The bounds importance reads, as a record.
fn node_record(n: LightNode) -> GpuLight {
    GpuLight {
        center: n.center.to_array(),
        radius: n.radius,
        axis: n.w.to_array(),
        phi: n.phi,
        cos_theta_o: n.cos_theta_o,
        cos_theta_e: n.cos_theta_e,
        ..Default::default()
    }
}

fn kind_code(k: MaterialKind) -> u32 {
    match k {
        MaterialKind::Diffuse => 0,
        MaterialKind::Glossy => 1,
        MaterialKind::Mirror => 2,
        MaterialKind::Dielectric => 3,
    }
}

impl<'a> SceneTables<'a> {
    /// The tables for the default accel's walk.
    pub fn build(res: &'a SceneResources) -> Result<SceneTables<'a>, String> {
        Self::build_with(res, Accel::default())
    }

    /// The tables for `accel`'s GPU walk over the scene's accel (`res.accel`, which must be
    /// the structure the walk lays out).
    pub fn build_with(res: &'a SceneResources, accel: Accel) -> Result<SceneTables<'a>, String> {
        let walk = accel.gpu_walk()?;
        let scene = res.scene.as_ref();
        let g = &scene.geometry;
        let (nodes, tris, scene_abs_max, walk_stack, two_level_layout) = match res
            .accel
            .as_two_level()
        {
            Some(tl) => {
                if !walk.instances {
                    return Err(format!(
                            "scene '{}' has {} instances: the GPU two-level walk takes accel {}, not '{accel}'",
                            scene.name,
                            g.instancing.instances.len(),
                            Accel::on_gpu()
                                .filter(|a| a.entry().gpu.is_some_and(|w| w.instances))
                                .map(|a| a.name())
                                .collect::<Vec<_>>()
                                .join(" or "),
                        ));
                }
                let t = super::two_level::TwoLevelTables::build(tl)?;
                let consts = t.layout_wgsl();
                (
                    Cow::Owned(t.node_words),
                    Cow::Owned(t.tris),
                    t.scene_abs_max,
                    1,
                    Some(consts),
                )
            }
            None => {
                let t = (walk.tables)(res)?;
                (t.node_words, t.tris, t.scene_abs_max, t.walk_stack, None)
            }
        };
        // An environment map's words go after the layout's node words (a new binding crashed
        // lavapipe, see upload_with_words); a scene without one keeps the accel's own array.
        let env_map_words = res
            .lights
            .environment()
            .map(|e| e.gpu_words())
            .unwrap_or_default();
        let env_words = env_map_words.len();
        let env_base = nodes.len() as u32;
        let tex_base = env_base + env_words as u32;
        let (texture_table, uv_base, texture_records) =
            texture_words(scene, tex_base, res.settings.texture_mips);
        let texture_words = texture_table.len();
        let nodes = if env_words == 0 && texture_words == 0 {
            nodes
        } else {
            let mut all = nodes.into_owned();
            all.extend_from_slice(&env_map_words);
            all.extend_from_slice(&texture_table);
            Cow::Owned(all)
        };
        let (lights, light_sampler, light_root) = light_records(scene, &res.lights);
        let (tri_light, tri_area) = res.lights.triangle_tables();
        let triangles = SceneTriangles {
            geometry: g,
            tri_light,
            tri_area,
            light_pmf: res.lights.power_cdf().1,
            light_trails: res.lights.bvh().map(|b| b.trails.as_slice()),
        };
        let has_normals = !g.normals.is_empty();
        let materials = res
            .bsdfs
            .iter()
            .zip(&scene.materials)
            .zip(&texture_records)
            .map(|((b, m), &texture_record)| GpuMaterial {
                kd: b.kd.to_array(),
                kind: kind_code(b.kind),
                ks: b.ks.to_array(),
                alpha: b.alpha,
                ke: m.ke.to_array(),
                ior: b.ior,
                p_spec: b.p_spec,
                emissive: m.is_emissive() as u32,
                kd_texture: m.kd_texture.map_or(0, |t| t + 1),
                normal_texture: m.normal_texture.map_or(0, |t| t + 1),
                opacity: m.opacity,
                alpha_mode: match m.alpha_mode {
                    AlphaMode::Opaque => ALPHA_OPAQUE,
                    AlphaMode::Mask(_) => ALPHA_MASK,
                    AlphaMode::Blend => ALPHA_BLEND,
                },
                alpha_cutoff: match m.alpha_mode {
                    AlphaMode::Mask(c) => c,
                    _ => 0.0,
                },
                texture_record,
            })
            .collect::<Vec<_>>();
        let c = &res.camera;
        let v3 = |v: Vec3| v.to_array();
        let camera = GpuCamera {
            eye: v3(c.eye),
            tan_half_x: c.tan_half_x,
            forward: v3(c.forward),
            tan_half_y: c.tan_half_y,
            right: v3(c.right),
            lens_radius: c.lens_radius,
            up: v3(c.up),
            focus_distance: c.focus_distance,
            width: c.width,
            height: c.height,
            thin_lens: c.is_thin_lens() as u32,
            _pad: 0,
        };
        let seed = res.settings.seed;
        let gs = GpuScene {
            camera,
            seed_lo: seed as u32,
            seed_hi: (seed >> 32) as u32,
            sampler_kind: match res.settings.sampler {
                SamplerKind::Sobol => 0,
                SamplerKind::Independent => 1,
                SamplerKind::PaddedSobol => 2,
            },
            num_lights: res.lights.len() as u32,
            num_triangles: g.triangles.len() as u32,
            has_normals: has_normals as u32,
            scene_abs_max,
            num_materials: materials.len() as u32,
            one: 1.0,
            light_sampler,
            light_root,
            first_directional: res.lights.directional().0,
            directional_pmf: res.lights.directional().1,
            tex_base,
            uv_base,
            ..Default::default()
        };
        let gs = match res.lights.environment() {
            Some(e) => {
                let (env_cos, env_sin) = e.rotation();
                let (env_width, env_height) = e.map_size();
                GpuScene {
                    env_radiance: e.scale().to_array(),
                    env_kind: e.kind_code(),
                    env_cos,
                    env_sin,
                    env_pmf: res.lights.environment_pmf(),
                    env_base,
                    env_width,
                    env_height,
                    ..gs
                }
            }
            None => gs,
        };
        Ok(SceneTables {
            walk,
            scene: gs,
            sobol: sobol_table(),
            nodes,
            walk_stack,
            tris,
            two_level_layout,
            triangles,
            materials,
            lights,
            env_words,
            texture_words,
            scene_name: &scene.name,
        })
    }

    /// Bytes of the accel layout on the GPU (node words and triangles).
    pub fn accel_bytes(&self) -> u64 {
        ((self.nodes.len() - self.env_words - self.texture_words) * 16
            + self.tris.len() * std::mem::size_of::<TriVerts>()) as u64
    }

    /// Bytes of the environment map on the GPU.
    pub fn environment_bytes(&self) -> u64 {
        (self.env_words * 16) as u64
    }

    /// Bytes of the textures and the triangles' texture coordinates on the GPU.
    pub fn texture_bytes(&self) -> u64 {
        (self.texture_words * 16) as u64
    }

    /// Triangle `i` of the scene as the `triangles` table holds it.
    pub fn triangle(&self, i: usize) -> GpuTriangle {
        self.triangles.get(i)
    }

    /// The scene's triangles, as the `triangles` table holds them (a copy for the tests; the
    /// upload makes them page by page).
    pub fn triangles(&self) -> Vec<GpuTriangle> {
        (0..self.triangles.len())
            .map(|i| self.triangles.get(i))
            .collect()
    }

    /// Element counts of the tables in [`pages::TABLES`] order, with `extra_words` node
    /// words after the layout's.
    pub fn table_lens(&self, extra_words: usize) -> [u64; 5] {
        [
            (self.nodes.len() + extra_words) as u64,
            self.tris.len() as u64,
            self.triangles.len() as u64,
            self.materials.len() as u64,
            self.lights.len() as u64,
        ]
    }

    /// The tables' pages on `ctx` (its binding and buffer sizes), with `extra_words` node
    /// words after the layout's; an error where they cannot fit the device ([`fit::check`]:
    /// the storage buffers per stage, the device-local memory).
    pub fn page_plan(&self, ctx: &GpuContext, extra_words: usize) -> Result<PagePlan, GpuError> {
        super::fit::check(
            self.scene_name,
            self.table_lens(extra_words),
            &super::fit::DeviceFit::of(ctx),
            false,
        )
    }

    /// Upload into bind group 1 (scene.wgsl's bindings); `library` is composed in.
    pub fn upload(&self, ctx: &GpuContext) -> Result<GpuResourceSet, GpuError> {
        self.upload_with_words(ctx, &[])
    }

    /// Upload into bind group 1 with `extra_words` appended to `bvh_nodes` after the
    /// layout's node words (from word `self.nodes.len()`). The irradiance cache
    /// (kernels/src/gpu/cache.rs) puts its tables there: new bindings crashed lavapipe (Mesa
    /// 22.3) in a render stage.
    ///
    /// Each table goes up in pages of the adapter's storage binding ([`PagePlan`]), written
    /// straight into the buffer's mapping or, for a large page, its staging chunks
    /// ([`GpuContext::buffer_with`]): the host holds no copy of the tables beyond their
    /// sources and at most one chunk of staging.
    pub fn upload_with_words(
        &self,
        ctx: &GpuContext,
        extra_words: &[[u32; 4]],
    ) -> Result<GpuResourceSet, GpuError> {
        use wgpu::BufferUsages as U;
        let plan = self.page_plan(ctx, extra_words.len())?;
        // An array binding needs one whole element even where the scene has no lights (the
        // shaders read none there: num_lights = 0).
        let no_light = [GpuLight::default()];
        let lights: &[GpuLight] = if self.lights.is_empty() {
            &no_light
        } else {
            &self.lights
        };
        let sources: [Vec<&[u8]>; 5] = [
            vec![
                bytemuck::cast_slice(&self.nodes),
                bytemuck::cast_slice(extra_words),
            ],
            vec![bytemuck::cast_slice(&self.tris)],
            Vec::new(),
            vec![bytemuck::cast_slice(&self.materials)],
            vec![bytemuck::cast_slice(lights)],
        ];
        let mut bufs = vec![
            ctx.buffer_init("scene uniform", bytemuck::bytes_of(&self.scene), U::UNIFORM)?,
            ctx.buffer_init("sobol table", bytemuck::cast_slice(&self.sobol), U::UNIFORM)?,
        ];
        let mut kinds = vec![BindKind::Uniform, BindKind::Uniform];
        for (t, k, _binding) in plan.bindings() {
            let spec = &pages::TABLES[t];
            let tp = &plan.tables[t];
            let range = tp.range(k);
            let elem = spec.elem_bytes as usize;
            let (lo, hi) = (range.start as usize, range.end as usize);
            let label = if tp.pages == 1 {
                spec.label.to_string()
            } else {
                format!("{} page {k} of {}", spec.label, tp.pages)
            };
            let size = ((hi - lo) * elem) as u64;
            let buf = ctx.buffer_with(&label, size, U::STORAGE, |at, dst| {
                let at = at as usize;
                let n = dst.len().min(size as usize - at);
                if t == pages::TRIANGLES {
                    self.write_triangles(lo, at, n, dst);
                } else {
                    copy_range(&sources[t], lo * elem + at, n, dst);
                }
            })?;
            bufs.push(buf);
            kinds.push(BindKind::StorageRead);
        }
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("scene"),
                entries: &layout_entries(&kinds),
            });
        let entries: Vec<wgpu::BindGroupEntry> = bufs
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene"),
            layout: &layout,
            entries: &entries,
        });
        ctx.check()?;
        let caps = super::float_caps::probe(ctx)?;
        let mut library =
            super::library_for_scene(caps, self.walk, self.two_level_layout.as_deref(), &plan);
        if self.two_level_layout.is_none() {
            // The flat walk's stack as deep as this tree, not as any tree the accel builds:
            // WGSL zero-fills it when an invocation starts.
            library.add(
                "walk_stack",
                super::walk_stack_wgsl(self.walk_stack, super::StackMemory::Private),
            );
        }
        if self.scene.env_kind != crate::environment::ENV_NONE {
            // Every kernel that samples lights or shades a miss compiles the environment in.
            library.set_flag("ENVIRONMENT");
        }
        // Spot and directional lights' code only where the scene has them.
        if self.lights.iter().any(|l| l.kind == LIGHT_SPOT) {
            library.set_flag("SPOT_LIGHTS");
        }
        if self.lights.iter().any(|l| l.kind == LIGHT_DIRECTIONAL) {
            library.set_flag("DIRECTIONAL_LIGHTS");
        }
        if self.materials.iter().any(|m| m.alpha_mode != ALPHA_OPAQUE) {
            // Traverse and shadow trace on through cut-out hits.
            library.set_flag("ALPHA");
        }
        if self.texture_words > 0 {
            // Shade and material look textured albedo up.
            library.set_flag("TEXTURES");
        }
        Ok(GpuResourceSet {
            library,
            prelude: "scene".into(),
            layout,
            bind_group,
            storage_buffers: plan.storage_buffers(),
            bytes: bufs.iter().map(|b| b.size()).sum(),
        })
    }

    /// Bytes `at .. at + n` of the triangles from triangle `lo` on into `dst`: made in
    /// parallel, a chunk at a time, into a small host buffer (the mapping is write-only).
    fn write_triangles(&self, lo: usize, at: usize, n: usize, mut dst: wgpu::WriteOnly<'_, [u8]>) {
        use rayon::prelude::*;
        const CHUNK: usize = 1 << 16;
        let elem = std::mem::size_of::<GpuTriangle>();
        let mut chunk = vec![GpuTriangle::default(); CHUNK.min(n.div_ceil(elem) + 1)];
        let mut b = at;
        while b < at + n {
            let first = b / elem;
            let count = chunk.len().min((at + n - first * elem).div_ceil(elem));
            chunk[..count]
                .par_iter_mut()
                .enumerate()
                .for_each(|(k, t)| *t = self.triangles.get(lo + first + k));
            let bytes: &[u8] = bytemuck::cast_slice(&chunk[..count]);
            let from = b - first * elem;
            let take = (bytes.len() - from).min(at + n - b);
            dst.slice(b - at..b - at + take)
                .copy_from_slice(&bytes[from..from + take]);
            b += take;
        }
    }
}

/// `len` bytes of the concatenation of `parts` from byte `from` (fewer where the parts end)
/// into `dst` from its start.
fn copy_range(parts: &[&[u8]], mut from: usize, len: usize, mut dst: wgpu::WriteOnly<'_, [u8]>) {
    let mut at = 0;
    for p in parts {
        if from >= p.len() {
            from -= p.len();
            continue;
        }
        let n = (p.len() - from).min(len - at);
        dst.slice(at..at + n).copy_from_slice(&p[from..from + n]);
        at += n;
        from = 0;
        if at == len {
            break;
        }
    }
}

/// Build the tables for `res` and upload them.
pub fn upload(ctx: &GpuContext, res: &SceneResources) -> Result<GpuResourceSet, GpuError> {
    upload_with(ctx, res, Accel::default())
}

/// Build the tables for `accel`'s walk over `res` and upload them.
pub fn upload_with(
    ctx: &GpuContext,
    res: &SceneResources,
    accel: Accel,
) -> Result<GpuResourceSet, GpuError> {
    SceneTables::build_with(res, accel)
        .map_err(GpuError::Other)?
        .upload(ctx)
}
