//! Instanced and moving scenes in the kernels: the accel a scene needs (flat for a scene
//! without instances, exactly as before; two-level otherwise), the shutter time of a path,
//! and hit attributes on a moving instance at the path's time.

use glam::Vec3;
use rayflow_accel::{
    build_accel_for, Accel, AccelError, AccelKind, AccelUse, InstanceMotion, InstancePose,
    MeshInput, TwoLevel, TwoLevelInstance,
};
use rayflow_scenes::{Instance, Pose, Scene};

use crate::surface::surface_at;

fn pose(p: &Pose) -> InstancePose {
    InstancePose {
        translate: p.translate,
        rotate: p.rotate,
        scale: p.scale,
    }
}

/// An instance's motion over the camera's shutter.
pub fn instance_motion(inst: &Instance, shutter: [f32; 2]) -> InstanceMotion {
    InstanceMotion {
        open: pose(&inst.open),
        close: pose(&inst.close),
        shutter,
    }
}

/// The path time for a sample `u` in [0, 1): uniform over the shutter interval.
#[inline]
pub fn shutter_time(shutter: [f32; 2], u: f32) -> f32 {
    shutter[0] + (shutter[1] - shutter[0]) * u
}

/// The accel of `scene`: `kind` over the flattened triangles for a scene without instances
/// (the static path, unchanged), else a [`TwoLevel`] whose bottom structures are the
/// instances' meshes plus, as identity instances, each run of triangles no instance placed.
pub fn build_scene_accel(kind: AccelKind, scene: &Scene) -> Result<Box<dyn Accel>, AccelError> {
    build_scene_accel_for(kind, scene, AccelUse::Cpu)
}

/// [`build_scene_accel`] for `user`: a flat accel for the GPU skips its CPU-only views
/// ([`AccelUse::Gpu`]); a two-level one is built for the CPU.
pub fn build_scene_accel_for(
    kind: AccelKind,
    scene: &Scene,
    user: AccelUse,
) -> Result<Box<dyn Accel>, AccelError> {
    let g = &scene.geometry;
    if g.instancing.is_empty() {
        return build_accel_for(kind, &g.positions, &g.triangles, user);
    }
    Ok(Box::new(build_two_level(kind, scene)?))
}

/// The two-level accel of a scene with instances (see [`build_scene_accel`]).
pub fn build_two_level(kind: AccelKind, scene: &Scene) -> Result<TwoLevel, AccelError> {
    let g = &scene.geometry;
    let inst = &g.instancing;
    let shutter = scene.camera.shutter;
    let mut meshes: Vec<MeshInput> = inst
        .meshes
        .iter()
        .map(|m| MeshInput {
            positions: &m.positions,
            triangles: &m.triangles,
        })
        .collect();
    let mut instances: Vec<TwoLevelInstance> = inst
        .instances
        .iter()
        .map(|i| TwoLevelInstance {
            mesh: i.mesh,
            first_prim: i.first_prim,
            motion: instance_motion(i, shutter),
        })
        .collect();
    // Runs of flattened triangles outside every instance: static world geometry.
    let mut covered: Vec<(u32, u32)> = inst
        .instances
        .iter()
        .map(|i| {
            let n = inst.meshes[i.mesh as usize].triangles.len() as u32;
            (i.first_prim, i.first_prim + n)
        })
        .collect();
    covered.sort_unstable();
    let mut start = 0u32;
    let total = g.triangles.len() as u32;
    for (lo, hi) in covered.into_iter().chain([(total, total)]) {
        if lo > start {
            meshes.push(MeshInput {
                positions: &g.positions,
                triangles: &g.triangles[start as usize..lo as usize],
            });
            instances.push(TwoLevelInstance {
                mesh: (meshes.len() - 1) as u32,
                first_prim: start,
                motion: InstanceMotion {
                    shutter,
                    ..InstanceMotion::fixed(InstancePose::IDENTITY)
                },
            });
        }
        start = start.max(hi);
    }
    TwoLevel::build(kind, &meshes, instances)
}

/// Surface attributes of flattened triangle `prim` at barycentrics (u, v) and `time`:
/// position, geometric and shading normals, material. A triangle of a moving instance is
/// evaluated on its local mesh and carried to the instance's pose at `time`; every other
/// triangle is the flattened one (bit for bit what [`surface_at`] gives).
pub fn surface_at_time(
    scene: &Scene,
    prim: u32,
    u: f32,
    v: f32,
    time: f32,
) -> (Vec3, Vec3, Vec3, u32) {
    let inst = &scene.geometry.instancing;
    let moving = inst
        .instance_of(prim)
        .map(|i| &inst.instances[i])
        .filter(|i| i.is_moving());
    let Some(instance) = moving else {
        return surface_at(scene, prim, u, v);
    };
    let mesh = &inst.meshes[instance.mesh as usize];
    let local = prim - instance.first_prim;
    let tri = mesh.triangles[local as usize];
    let [a, b, c] = tri.map(|k| mesh.positions[k as usize]);
    let w = 1.0 - u - v;
    let pose = instance_motion(instance, scene.camera.shutter).pose_at(time);
    let p = pose.to_world(a * w + b * u + c * v);
    let ng_local = (b - a).cross(c - a);
    let ng = pose.normal_to_world(ng_local);
    let ns = if mesh.normals.is_empty() {
        ng
    } else {
        let [na, nb, nc] = tri.map(|k| mesh.normals[k as usize]);
        let n = pose.normal_to_world(na * w + nb * u + nc * v);
        if n == Vec3::ZERO {
            ng
        } else {
            n
        }
    };
    (p, ng, ns, scene.geometry.tri_material[prim as usize])
}
