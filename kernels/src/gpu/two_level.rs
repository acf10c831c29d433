//! accel's two-level structure ([`rayflow_accel::TwoLevel`]) as GPU tables, walked by
//! two_level.wgsl: the top BVH, one [`GpuInstance`] per instance, the moving instances by
//! first prim, then every mesh's BVH2 (links rebased), all as `bvh_nodes` words, and the
//! meshes' triangles concatenated as `bvh_tris`. The offsets go into the generated module
//! `two_level_layout`.

use bytemuck::Zeroable;
use rayflow_accel::{InstancePose, TwoLevel};

use super::types::{Bvh2Node, TriVerts};

/// An instance as two_level.wgsl reads it (seven vec4 words; tests/gpu_layout.rs checks it
/// against the WGSL struct of the same name).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuInstance {
    pub open_translate: [f32; 3],
    /// Node index of the mesh BVH2's root in `bvh_nodes`.
    pub root: u32,
    pub open_rotate: [f32; 4],
    pub open_scale: [f32; 3],
    pub first_prim: u32,
    pub close_translate: [f32; 3],
    /// 1 when open != close (else the walk uses the open pose exactly, as the CPU does).
    pub moving: u32,
    pub close_rotate: [f32; 4],
    pub close_scale: [f32; 3],
    pub _pad0: u32,
    pub shutter: [f32; 2],
    pub _pad1: [u32; 2],
}

const INSTANCE_WORDS: usize = 7;

/// The two-level tables and where their parts start.
pub struct TwoLevelTables {
    pub node_words: Vec<[u32; 4]>,
    pub tris: Vec<TriVerts>,
    /// Dilation scale of the slab test: the largest coordinate of the world boxes and of
    /// every mesh in its own space.
    pub scene_abs_max: f32,
    pub top_nodes: u32,
    /// Word offsets of the instance records and of the moving-instance ranges.
    pub instances_at: u32,
    pub moving: u32,
    pub moving_at: u32,
    /// Stack entries of the top walk and of the mesh walks (the trees' depths).
    pub top_stack: u32,
    pub mesh_stack: u32,
    /// The camera's shutter (every instance carries it), for raygen's path times.
    pub shutter: [f32; 2],
}

fn pose_parts(p: &InstancePose) -> ([f32; 3], [f32; 4], [f32; 3]) {
    (
        p.translate.to_array(),
        p.rotate.to_array(),
        p.scale.to_array(),
    )
}

impl TwoLevelTables {
    /// The tables of `tl`, whose meshes must be BVH2s (the walk is a BVH2 walk).
    pub fn build(tl: &TwoLevel) -> Result<TwoLevelTables, String> {
        let top = tl.top();
        let mut words: Vec<[u32; 4]> = bytemuck::cast_slice(&top.nodes).to_vec();
        let instances_at = words.len() as u32;
        let mut records: Vec<GpuInstance> = tl
            .instances()
            .iter()
            .map(|i| {
                let (ot, or, os) = pose_parts(&i.motion.open);
                let (ct, cr, cs) = pose_parts(&i.motion.close);
                GpuInstance {
                    open_translate: ot,
                    open_rotate: or,
                    open_scale: os,
                    first_prim: i.first_prim,
                    close_translate: ct,
                    close_rotate: cr,
                    close_scale: cs,
                    moving: i.motion.is_moving() as u32,
                    shutter: i.motion.shutter,
                    ..Default::default()
                }
            })
            .collect();
        // Space for the records (filled once the roots are known) and the moving ranges.
        words.resize(words.len() + INSTANCE_WORDS * records.len(), [0; 4]);
        let moving_at = words.len() as u32;
        let mut moving: Vec<[u32; 4]> = tl
            .instances()
            .iter()
            .enumerate()
            .filter(|(_, i)| i.motion.is_moving())
            .map(|(k, i)| {
                let n = tl.meshes()[i.mesh as usize].stats().triangles as u32;
                [i.first_prim, i.first_prim + n, k as u32, 0]
            })
            .collect();
        moving.sort_unstable();
        words.extend_from_slice(&moving);
        // Nodes are two words: start the meshes on an even word.
        if words.len() % 2 == 1 {
            words.push([0; 4]);
        }
        let mut tris: Vec<TriVerts> = Vec::new();
        let mut roots = Vec::with_capacity(tl.meshes().len());
        let mut scene_abs_max = top.nodes.first().map_or(0.0, |n| {
            n.lo.iter().chain(&n.hi).fold(0.0f32, |m, v| m.max(v.abs()))
        });
        let mut mesh_stack = 1u32;
        for (m, mesh) in tl.meshes().iter().enumerate() {
            let bvh = mesh.as_bvh2().ok_or_else(|| {
                format!(
                    "the GPU two-level walk needs BVH2 meshes; mesh {m} has accel '{}' (use accel = \"bvh2\")",
                    mesh.stats().backend
                )
            })?;
            let node_base = (words.len() / 2) as u32;
            let tri_base = tris.len() as u32;
            roots.push(node_base);
            let nodes: Vec<Bvh2Node> = bvh
                .nodes()
                .iter()
                .map(|n| {
                    let mut n = *n;
                    n.left_or_first += if n.count == 0 { node_base } else { tri_base };
                    n
                })
                .collect();
            words.extend_from_slice(bytemuck::cast_slice(&nodes));
            tris.extend_from_slice(bvh.tris());
            scene_abs_max = scene_abs_max.max(bvh.scene_abs_max());
            mesh_stack = mesh_stack.max(mesh.stats().max_depth);
        }
        for (rec, inst) in records.iter_mut().zip(tl.instances()) {
            rec.root = roots[inst.mesh as usize];
        }
        let at = instances_at as usize;
        words[at..at + INSTANCE_WORDS * records.len()]
            .copy_from_slice(bytemuck::cast_slice(&records));
        if tris.is_empty() {
            // bvh_tris must not be an empty binding.
            tris.push(TriVerts::zeroed());
        }
        Ok(TwoLevelTables {
            node_words: words,
            tris,
            scene_abs_max,
            top_nodes: top.nodes.len() as u32,
            instances_at,
            moving: moving.len() as u32,
            moving_at,
            top_stack: top.depth + 2,
            mesh_stack,
            shutter: tl
                .instances()
                .first()
                .map_or([0.0; 2], |i| i.motion.shutter),
        })
    }

    /// The generated module `two_level_layout`.
    pub fn layout_wgsl(&self) -> String {
        layout_wgsl(
            self.top_nodes,
            self.instances_at,
            self.moving,
            self.moving_at,
            self.top_stack,
            self.mesh_stack,
            self.shutter,
        )
    }
}

/// `two_level_layout` for given offsets (an empty structure by default, so the module
/// composes on its own).
pub fn layout_wgsl(
    top_nodes: u32,
    instances_at: u32,
    moving: u32,
    moving_at: u32,
    top_stack: u32,
    mesh_stack: u32,
    shutter: [f32; 2],
) -> String {
    format!(
        "// two_level_layout (generated by kernels/src/gpu/two_level.rs)\n\
         const TL_TOP_NODES: u32 = {top_nodes}u;\n\
         const TL_INSTANCES: u32 = {instances_at}u;\n\
         const TL_MOVING: u32 = {moving}u;\n\
         const TL_MOVING_AT: u32 = {moving_at}u;\n\
         const TL_TOP_STACK: u32 = {}u;\n\
         const TL_MESH_STACK: u32 = {}u;\n\
         const TL_SHUTTER: vec2<f32> = vec2<f32>({:?}, {:?});\n",
        top_stack.max(1),
        mesh_stack.max(1),
        shutter[0],
        shutter[1]
    )
}
