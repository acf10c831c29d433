//! The WGSL watertight triangle test and the BVH2 traversal (closest and any hit) agree with
//! the CPU on a few thousand random rays in the Cornell box: same hit/miss and prim, t within
//! 1e-6 relative. Rays aimed exactly at triangle edges and vertices exercise the tie rule:
//! those need bit-identical arithmetic, which the kernels get from correctly rounded
//! reciprocals and quotients (float_caps) and products kept out of FMAs (mul_rn); they may
//! differ on at most 1% of the edge rays (none on lavapipe), interior rays on none.

mod gpu_common;

use rayflow::accel::{intersect_triangle, Hit, Ray, RayPrecomp};
use rayflow::config::Accel;
use rayflow::config::Variant;
use rayflow::kernels::gpu::SceneTables;
use rayflow::pipeline::gpu::{bytemuck, run_probe, Probe};
use rayflow::scenes::Vec3;

use gpu_common::{relative_diff, Rng};

const PROBE: &str = r#"
// #import accel
@group(0) @binding(0) var<storage, read> rays: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> prims: array<u32>;
@group(0) @binding(2) var<storage, read_write> output: array<vec4<u32>>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&prims) { return; }
    let o = rays[2u * i];
    let d = rays[2u * i + 1u];
    // One triangle test against prims[i], the closest hit, and the any-hit flag.
    let t = triangles_get(prims[i]);
    let th = intersect_triangle(ray_precomp(o.xyz, d.xyz), t.p0, t.p1, t.p2, o.w, d.w);
    output[3u * i] = vec4<u32>(select(0u, 1u, th.hit), bitcast<u32>(th.t), bitcast<u32>(th.u), bitcast<u32>(th.v));
    let h = bvh_closest(o.xyz, o.w, d.xyz, d.w);
    output[3u * i + 1u] = vec4<u32>(bitcast<u32>(h.t), h.prim, bitcast<u32>(h.u), bitcast<u32>(h.v));
    let pre = ray_precomp(o.xyz, d.xyz);
    output[3u * i + 2u] = vec4<u32>(select(0u, 1u, bvh_occluded(o.xyz, o.w, d.xyz, d.w)), bitcast<u32>(pre.sx), bitcast<u32>(pre.sy), bitcast<u32>(pre.sz));
}
"#;

#[test]
fn triangle_and_bvh_match_cpu() {
    check_walk(Accel::Bvh2);
}

#[test]
fn stackless_walk_matches_cpu() {
    check_walk(Accel::Bvh2Stackless);
}

#[test]
fn cwbvh_walk_matches_cpu() {
    check_walk(Accel::Cwbvh);
}

fn check_walk(accel: Accel) {
    let Some(ctx) = gpu_or_skip!() else { return };
    let res = gpu_common::resources("cornell", 16, 16, &Variant::default());
    let tables = SceneTables::build_with(&res, accel).unwrap();
    let set = tables.upload(&ctx).unwrap();
    let scene = res.scene.as_ref();
    let ntri = scene.geometry.triangles.len() as u32;
    let (lo, hi) = gpu_common::vertex_bounds(&scene.geometry.positions);
    let mut rng = Rng(42);
    let mut rays: Vec<Ray> = Vec::new();
    let mut prims: Vec<u32> = Vec::new();
    let rand_dir = |rng: &mut Rng| loop {
        let v = Vec3::new(
            rng.unit() * 2.0 - 1.0,
            rng.unit() * 2.0 - 1.0,
            rng.unit() * 2.0 - 1.0,
        );
        if v.length_squared() > 1e-4 && v.length_squared() <= 1.0 {
            return v.normalize();
        }
    };
    for i in 0..4000u32 {
        let prim = rng.next_u32() % ntri;
        let [a, b, c] = scene.triangle(prim as usize);
        let o = match i % 3 {
            0 => res.camera.eye,
            _ => lo + (hi - lo) * Vec3::new(rng.unit(), rng.unit(), rng.unit()),
        };
        // Aim at: a random interior point, an edge midpoint or a vertex of `prim`.
        let target = match i % 5 {
            0 => (a + b) * 0.5,
            1 => a,
            2 => (b + c) * 0.5,
            _ => {
                let (u, v) = (rng.unit(), rng.unit());
                let (u, v) = if u + v > 1.0 {
                    (1.0 - u, 1.0 - v)
                } else {
                    (u, v)
                };
                a * (1.0 - u - v) + b * u + c * v
            }
        };
        let d = if i % 11 == 0 {
            rand_dir(&mut rng)
        } else {
            target - o
        };
        let tmax = if i % 13 == 0 {
            0.5 + rng.unit()
        } else {
            f32::INFINITY
        };
        rays.push(Ray {
            origin: o,
            tmin: 0.0,
            dir: d,
            tmax,
        });
        prims.push(prim);
    }
    let prims_in: &[u8] = bytemuck::cast_slice(&prims);
    let out = gpu_common::run_ray_probe(&ctx, &set, PROBE, &rays, &[prims_in], 3);
    let caps = rayflow::kernels::gpu::float_caps::probe(&ctx).unwrap();
    let mut bad = Vec::new();
    let mut bad_edge = Vec::new();
    let (mut tri_hits, mut bvh_hits, mut pre_diff) = (0, 0, 0);
    for (i, r) in rays.iter().enumerate() {
        // The CPU's shear (accel's RayPrecomp): Sx = d[kx] * (1 / d[kz]).
        let ad = r.dir.abs();
        let kz = if ad.x >= ad.y && ad.x >= ad.z {
            0
        } else if ad.y >= ad.z {
            1
        } else {
            2
        };
        let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
        if r.dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let rz = 1.0 / r.dir[kz];
        let g = out[3 * i + 2];
        if [r.dir[kx] * rz, r.dir[ky] * rz, rz].map(f32::to_bits) != [g[1], g[2], g[3]] {
            pre_diff += 1;
        }
        let edge_ray = i % 5 < 3 && i % 11 != 0;
        let bad = if edge_ray { &mut bad_edge } else { &mut bad };
        let [a, b, c] = scene.triangle(prims[i] as usize);
        let cpu_t = intersect_triangle(&RayPrecomp::new(r), a, b, c, r.tmin, r.tmax);
        let g = out[3 * i];
        match (cpu_t, g[0] != 0) {
            (None, false) => {}
            (Some((t, u, v)), true) => {
                tri_hits += 1;
                let (gt, gu, gv) = (
                    f32::from_bits(g[1]),
                    f32::from_bits(g[2]),
                    f32::from_bits(g[3]),
                );
                if relative_diff(t, gt) > 1e-6 || (u - gu).abs() > 1e-5 || (v - gv).abs() > 1e-5 {
                    bad.push(format!(
                        "ray {i} triangle {}: cpu ({t}, {u}, {v}) gpu ({gt}, {gu}, {gv})",
                        prims[i]
                    ));
                }
            }
            (c, _) => bad.push(format!(
                "ray {i} triangle {}: cpu {c:?}, gpu hit={} o={:?} d={:?}",
                prims[i],
                g[0],
                r.origin.to_array(),
                r.dir.to_array()
            )),
        }
        let h: Hit = res.accel.intersect(r);
        let g = out[3 * i + 1];
        let (gt, gp) = (f32::from_bits(g[0]), g[1]);
        if h.prim != gp || (h.is_hit() && relative_diff(h.t, gt) > 1e-6) {
            bad.push(format!(
                "ray {i} closest: cpu (t {}, prim {}) gpu (t {gt}, prim {gp})",
                h.t, h.prim
            ));
        }
        bvh_hits += h.is_hit() as u32;
        let occ = res.accel.occluded(r);
        if occ != (out[3 * i + 2][0] != 0) {
            bad.push(format!(
                "ray {i} any hit: cpu {occ} gpu {}",
                out[3 * i + 2][0]
            ));
        }
    }
    let edge_rays = (0..rays.len()).filter(|i| i % 5 < 3 && i % 11 != 0).count();
    eprintln!(
        "{accel}, {caps:?}: {} rays: {tri_hits} single-triangle hits, {bvh_hits} closest hits, shear differs on {pre_diff}; {} mismatches on interior rays, {} on {edge_rays} edge/vertex rays",
        rays.len(),
        bad.len(),
        bad_edge.len()
    );
    for m in bad_edge.iter().take(6) {
        eprintln!("  edge: {m}");
    }
    assert!(
        tri_hits > 1000 && bvh_hits > 3000,
        "the rays must exercise hits"
    );
    gpu_common::assert_ray_mismatches(&ctx, &bad, &bad_edge, edge_rays);
}

const OFFSET_PROBE: &str = r#"
// #import offset
@group(0) @binding(0) var<storage, read> input: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> output: array<vec4<f32>>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if 2u * i >= arrayLength(&input) { return; }
    output[i] = vec4<f32>(offset_ray_origin(input[2u * i].xyz, input[2u * i + 1u].xyz), 0.0);
}
"#;

#[test]
fn ray_offset_matches_cpu_bit_exactly() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let mut rng = Rng(9);
    let mut data: Vec<[f32; 4]> = Vec::new();
    for i in 0..4000u32 {
        let scale = [1e-3f32, 0.02, 1.0, 550.0, 1e5][i as usize % 5];
        let mut p = [0.0f32; 3].map(|_| (rng.unit() * 2.0 - 1.0) * scale);
        if i % 7 == 0 {
            p[(i as usize / 7) % 3] = 0.0; // a coordinate exactly zero (the Cornell x = 0 wall)
        }
        let n = Vec3::new(
            rng.unit() * 2.0 - 1.0,
            rng.unit() * 2.0 - 1.0,
            rng.unit() * 2.0 - 1.0,
        )
        .normalize_or_zero();
        data.push([p[0], p[1], p[2], 0.0]);
        data.push(n.extend(0.0).to_array());
    }
    let lib = rayflow::kernels::gpu::library();
    let out = run_probe(
        &ctx,
        &Probe {
            source: lib
                .compose_source("probe", OFFSET_PROBE, &[])
                .unwrap()
                .source,
            entry: "main",
            inputs: vec![bytemuck::cast_slice(&data).to_vec()],
            output_bytes: data.len() as u64 / 2 * 16,
            workgroups: (data.len() as u32 / 2).div_ceil(64),
            resources: None,
        },
    )
    .unwrap();
    let out: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&out);
    let mut bad = Vec::new();
    for (i, g) in out.iter().enumerate() {
        let (p, n) = (
            Vec3::from_slice(&data[2 * i][..3]),
            Vec3::from_slice(&data[2 * i + 1][..3]),
        );
        let c = rayflow::accel::offset_ray_origin(p, n);
        if c.to_array().map(f32::to_bits) != [g[0], g[1], g[2]].map(f32::to_bits) {
            bad.push(format!("p {p} n {n}: cpu {c} gpu {g:?}"));
        }
    }
    assert!(
        bad.is_empty(),
        "{} of {} differ, e.g.\n{}",
        bad.len(),
        out.len(),
        bad[..bad.len().min(8)].join("\n")
    );
}
