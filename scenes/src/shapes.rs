//! Generated closed meshes: a UV sphere (poles welded, seam shared) and an axis-aligned box.

use std::f32::consts::PI;

use crate::Vec3;

/// A closed, watertight UV sphere: `segments` around (clamped to 3..=32768), `rings` latitude
/// bands (clamped to 2..=32768),
/// shared vertices, one vertex per pole; `2·segments·(rings−1)` triangles. Counter-clockwise
/// (front) faces point outward, or towards the centre when `inward`.
pub fn uv_sphere(
    center: Vec3,
    radius: f32,
    segments: u32,
    rings: u32,
    inward: bool,
) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let s = segments.clamp(3, 1 << 15);
    let r = rings.clamp(2, 1 << 15);
    let mut positions = Vec::with_capacity((s * (r - 1) + 2) as usize);
    positions.push(center + Vec3::new(0.0, radius, 0.0));
    for i in 1..r {
        let theta = PI * i as f32 / r as f32;
        let (st, ct) = theta.sin_cos();
        for j in 0..s {
            let phi = 2.0 * PI * j as f32 / s as f32;
            let (sp, cp) = phi.sin_cos();
            positions.push(center + radius * Vec3::new(st * cp, ct, st * sp));
        }
    }
    positions.push(center - Vec3::new(0.0, radius, 0.0));
    let north = 0u32;
    let south = (positions.len() - 1) as u32;
    let ring = |i: u32, j: u32| 1 + (i - 1) * s + j % s; // i in 1..r
    let mut tris = Vec::with_capacity((2 * s * (r - 1)) as usize);
    for j in 0..s {
        tris.push([north, ring(1, j + 1), ring(1, j)]);
    }
    for i in 1..r - 1 {
        for j in 0..s {
            let (a0, a1, b0, b1) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            tris.push([a0, a1, b1]);
            tris.push([a0, b1, b0]);
        }
    }
    for j in 0..s {
        tris.push([ring(r - 1, j), ring(r - 1, j + 1), south]);
    }
    if inward {
        for t in &mut tris {
            t.swap(1, 2);
        }
    }
    (positions, tris)
}

/// A closed box with 8 shared vertices and 12 triangles facing outward.
pub fn box_mesh(min: Vec3, max: Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let corner = |i: u32| {
        Vec3::new(
            if i & 1 != 0 { max.x } else { min.x },
            if i & 2 != 0 { max.y } else { min.y },
            if i & 4 != 0 { max.z } else { min.z },
        )
    };
    let positions: Vec<Vec3> = (0..8).map(corner).collect();
    // Each face as a cycle of corner ids, with its outward axis.
    let faces: [([u32; 4], Vec3); 6] = [
        ([0, 4, 6, 2], -Vec3::X),
        ([1, 3, 7, 5], Vec3::X),
        ([0, 1, 5, 4], -Vec3::Y),
        ([2, 6, 7, 3], Vec3::Y),
        ([0, 2, 3, 1], -Vec3::Z),
        ([4, 5, 7, 6], Vec3::Z),
    ];
    let mut tris = Vec::with_capacity(12);
    for (q, out) in faces {
        let n = (corner(q[1]) - corner(q[0])).cross(corner(q[2]) - corner(q[0]));
        // Keep the cycle if it is counter-clockwise seen from outside (also for min > max).
        let q = if n.dot(out * (max - min).signum()) >= 0.0 {
            q
        } else {
            [q[0], q[3], q[2], q[1]]
        };
        tris.push([q[0], q[1], q[2]]);
        tris.push([q[0], q[2], q[3]]);
    }
    (positions, tris)
}
