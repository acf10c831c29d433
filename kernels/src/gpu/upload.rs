//! SceneResources on the GPU: the tables (built on the CPU, testable without a device) and
//! their upload into bind group 1 as declared in scene.wgsl.

use crate::config::SamplerKind;
use glam::Vec3;
use rayflow_pipeline::gpu::{layout_entries, BindKind, GpuContext, GpuError, GpuResourceSet};
use rayflow_scenes::{MaterialKind, Scene};

use super::types::*;
use crate::accels::{Accel, GpuWalk};
use crate::config::LightSamplerKind;
use crate::light_bvh::LightNode;
use crate::lights::{LightRef, LightSampler, NOT_A_LIGHT};
use crate::resources::SceneResources;

/// Everything bind group 1 holds, as Pod arrays.
pub struct SceneTables {
    /// The accel's GPU walk, which the tables are laid out for.
    pub walk: &'static GpuWalk,
    pub scene: GpuScene,
    pub sobol: Vec<[u32; 4]>,
    /// The layout's node words (`bvh_nodes`): Bvh2Node as two vec4s (stack, stackless),
    /// CwBvhNode as five (cwbvh).
    pub nodes: Vec<[u32; 4]>,
    /// Stack entries the layout's walk needs for this tree (its depth; 1 when stackless).
    pub walk_stack: u32,
    pub tris: Vec<TriVerts>,
    /// The generated `two_level_layout` module of a scene with instances (its accel is a
    /// two-level structure, walked by two_level.wgsl); None for a flat accel.
    pub two_level_layout: Option<String>,
    pub triangles: Vec<GpuTriangle>,
    pub materials: Vec<GpuMaterial>,
    pub lights: Vec<GpuLight>,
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

/// The light table of bind group 1, encoded from the CPU's [`LightSampler`] (one builder
/// for both): the records (lights, then the BVH's interior nodes) and per scene triangle
/// its power pmf, area and bit trail, as lights.wgsl reads them.
pub struct LightTable {
    pub records: Vec<GpuLight>,
    pub tri_pmf: Vec<f32>,
    pub tri_area: Vec<f32>,
    pub tri_trail: Vec<u32>,
    /// [`LIGHT_SAMPLER_POWER`] or [`LIGHT_SAMPLER_BVH`].
    pub sampler: u32,
    pub root: u32,
}

pub fn light_table(scene: &Scene, sampler: &LightSampler) -> LightTable {
    let (cdf, pmf) = sampler.power_cdf();
    let (tri_light, tri_area) = sampler.triangle_tables();
    let bvh = sampler.bvh();
    let node = |k: usize| bvh.map(|b| b.nodes[k]);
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
            }
            r
        })
        .collect();
    if let Some(b) = bvh {
        records.extend(b.nodes[records.len()..].iter().map(|n| GpuLight {
            kind: LIGHT_NODE,
            index: n.children[0],
            second: n.children[1],
            ..node_record(*n)
        }));
    }
    let tri_pmf = tri_light
        .iter()
        .map(|&k| {
            if k == NOT_A_LIGHT {
                0.0
            } else {
                pmf[k as usize]
            }
        })
        .collect();
    let tri_trail = tri_light
        .iter()
        .map(|&k| match bvh {
            Some(b) if k != NOT_A_LIGHT => b.trails[k as usize],
            _ => 0,
        })
        .collect();
    LightTable {
        records,
        tri_pmf,
        tri_area: tri_area.to_vec(),
        tri_trail,
        sampler: match sampler.kind() {
            LightSamplerKind::Power => LIGHT_SAMPLER_POWER,
            LightSamplerKind::Bvh => LIGHT_SAMPLER_BVH,
        },
        root: bvh.map_or(0, |b| b.root),
    }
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

impl SceneTables {
    /// The tables for the default accel's walk.
    pub fn build(res: &SceneResources) -> Result<SceneTables, String> {
        Self::build_with(res, Accel::default())
    }

    /// The tables for `accel`'s GPU walk over the scene's accel (`res.accel`, which must be
    /// the structure the walk lays out).
    pub fn build_with(res: &SceneResources, accel: Accel) -> Result<SceneTables, String> {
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
                (t.node_words, t.tris, t.scene_abs_max, 1, Some(consts))
            }
            None => {
                let t = (walk.tables)(res)?;
                (t.node_words, t.tris, t.scene_abs_max, t.walk_stack, None)
            }
        };
        let lt = light_table(scene, &res.lights);
        let has_normals = !g.normals.is_empty();
        let triangles = g
            .triangles
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let p = |k: usize| g.positions[t[k] as usize].to_array();
                let n = |k: usize| {
                    if has_normals {
                        g.normals[t[k] as usize].to_array()
                    } else {
                        [0.0; 3]
                    }
                };
                GpuTriangle {
                    p0: p(0),
                    p1: p(1),
                    p2: p(2),
                    n0: n(0),
                    n1: n(1),
                    n2: n(2),
                    material: g.tri_material[i],
                    light_pmf: lt.tri_pmf[i],
                    area: lt.tri_area[i],
                    light_trail: lt.tri_trail[i],
                    ..Default::default()
                }
            })
            .collect();
        let materials = res
            .bsdfs
            .iter()
            .zip(&scene.materials)
            .map(|(b, m)| GpuMaterial {
                kd: b.kd.to_array(),
                kind: kind_code(b.kind),
                ks: b.ks.to_array(),
                alpha: b.alpha,
                ke: m.ke.to_array(),
                ior: b.ior,
                p_spec: b.p_spec,
                emissive: m.is_emissive() as u32,
                ..Default::default()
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
            },
            num_lights: res.lights.len() as u32,
            num_triangles: g.triangles.len() as u32,
            has_normals: has_normals as u32,
            scene_abs_max,
            num_materials: materials.len() as u32,
            one: 1.0,
            light_sampler: lt.sampler,
            light_root: lt.root,
            ..Default::default()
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
            lights: lt.records,
        })
    }

    /// Bytes of the accel layout on the GPU (node words and triangles).
    pub fn accel_bytes(&self) -> u64 {
        (self.nodes.len() * 16 + self.tris.len() * std::mem::size_of::<TriVerts>()) as u64
    }

    /// Upload into bind group 1 (scene.wgsl's bindings); `library` is composed in.
    pub fn upload(&self, ctx: &GpuContext) -> Result<GpuResourceSet, GpuError> {
        self.upload_with_extra(ctx, Vec::new(), &[])
    }

    /// Upload into bind group 1 with `extra` buffers bound after the scene's seven
    /// (bindings 7, 8, ...), which the modules that use them declare themselves, and
    /// `extra_words` appended to `bvh_nodes` after the layout's node words (from word
    /// `self.nodes.len()`). The irradiance cache (kernels/src/gpu/cache.rs) puts its tables
    /// there: new bindings crashed lavapipe (Mesa 22.3) in a render stage.
    pub fn upload_with_extra(
        &self,
        ctx: &GpuContext,
        extra: Vec<(wgpu::Buffer, BindKind)>,
        extra_words: &[[u32; 4]],
    ) -> Result<GpuResourceSet, GpuError> {
        use wgpu::BufferUsages as U;
        let st = U::STORAGE;
        let nodes: std::borrow::Cow<[[u32; 4]]> = if extra_words.is_empty() {
            std::borrow::Cow::Borrowed(&self.nodes)
        } else {
            std::borrow::Cow::Owned([self.nodes.as_slice(), extra_words].concat())
        };
        // An array binding needs one whole element even where the scene has no lights (the
        // shaders read none there: num_lights = 0).
        let lights: std::borrow::Cow<[GpuLight]> = if self.lights.is_empty() {
            std::borrow::Cow::Owned(vec![GpuLight::default()])
        } else {
            std::borrow::Cow::Borrowed(&self.lights)
        };
        let mut bufs = vec![
            ctx.buffer_init("scene uniform", bytemuck::bytes_of(&self.scene), U::UNIFORM)?,
            ctx.buffer_init("sobol table", bytemuck::cast_slice(&self.sobol), U::UNIFORM)?,
            ctx.buffer_init("bvh2 nodes", bytemuck::cast_slice(&nodes), st)?,
            ctx.buffer_init("bvh2 triangles", bytemuck::cast_slice(&self.tris), st)?,
            ctx.buffer_init("triangles", bytemuck::cast_slice(&self.triangles), st)?,
            ctx.buffer_init("materials", bytemuck::cast_slice(&self.materials), st)?,
            ctx.buffer_init("lights", bytemuck::cast_slice(&lights), st)?,
        ];
        let mut kinds = vec![
            BindKind::Uniform,
            BindKind::Uniform,
            BindKind::StorageRead,
            BindKind::StorageRead,
            BindKind::StorageRead,
            BindKind::StorageRead,
            BindKind::StorageRead,
        ];
        let extra_storage = extra
            .iter()
            .filter(|(_, k)| *k != BindKind::Uniform)
            .count() as u32;
        for (b, k) in extra {
            bufs.push(b);
            kinds.push(k);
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
        Ok(GpuResourceSet {
            library: super::library_for_scene(caps, self.walk, self.two_level_layout.as_deref()),
            prelude: "scene".into(),
            layout,
            bind_group,
            storage_buffers: 5 + extra_storage,
            bytes: bufs.iter().map(|b| b.size()).sum(),
        })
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
