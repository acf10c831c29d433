//! The WGSL sampler equals the CPU sampler bit for bit: Owen-scrambled Sobol (sobol_burley
//! 0.5 ported) as one sequence and padded, the independent hash sampler, and the per-pixel
//! seed.

mod gpu_common;

use rayflow::config::{SamplerKind, Variant};
use rayflow::kernels::gpu::SceneTables;
use rayflow::kernels::sampler::{pixel_seed, Sampler};

use gpu_common::Rng;
use rayflow::pipeline::gpu::bytemuck;

const PROBE: &str = r#"
// #import sampler
@group(0) @binding(0) var<storage, read> input: array<vec4<u32>>;
@group(0) @binding(1) var<storage, read_write> output: array<vec4<u32>>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&input) { return; }
    let q = input[i];
    // (index, dim, seed, kind): kind 0/1/2 get (Sobol / independent / padded Sobol),
    // 3 pixel_seed(index), 4/5/6 get4 (dim = set).
    if q.w == 3u {
        output[i] = vec4<u32>(pixel_seed(q.x), 0u, 0u, 0u);
    } else if q.w >= 4u {
        output[i] = bitcast<vec4<u32>>(sampler_get4_kind(q.w - 4u, q.z, q.x, q.y));
    } else {
        output[i] = vec4<u32>(bitcast<u32>(sampler_get_kind(q.w, q.z, q.x, q.y)), 0u, 0u, 0u);
    }
}
"#;

#[test]
fn sampler_matches_cpu_bit_exactly() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let variant = Variant {
        seed: 0x1234_5678_9abc_def0,
        ..Variant::default()
    };
    let res = gpu_common::resources("cornell", 16, 16, &variant);
    let set = SceneTables::build(&res).unwrap().upload(&ctx).unwrap();
    let mut rng = Rng(7);
    let mut q: Vec<[u32; 4]> = Vec::new();
    for i in 0..6000u32 {
        let index = match i % 4 {
            0 => i,                        // small, consecutive
            1 => rng.next_u32() & 0xffff,  // any index of the first block
            2 => rng.next_u32() & 0x3ffff, // later blocks (fresh scramble)
            _ => rng.next_u32(),
        };
        let dim = if i % 7 == 0 {
            250 + rng.next_u32() % 12
        } else {
            rng.next_u32() % 64
        };
        let seed = rng.next_u32();
        let kind = i % 3;
        q.push([index, dim, seed, kind]);
    }
    for p in 0..1000u32 {
        q.push([p * 37 + 11, 0, 0, 3]);
    }
    for i in 0..3000u32 {
        let index = if i % 3 == 0 {
            i
        } else {
            rng.next_u32() & if i % 3 == 1 { 0xffff } else { 0x3ffff }
        };
        let set = if i % 9 == 0 {
            60 + rng.next_u32() % 8
        } else {
            rng.next_u32() % 16
        };
        q.push([index, set, rng.next_u32(), 4 + i % 3]);
    }
    let out = gpu_common::run_scene_probe(
        &ctx,
        &set,
        PROBE,
        vec![bytemuck::cast_slice(&q).to_vec()],
        q.len(),
        1,
    );
    let mut bad = Vec::new();
    for (k, (qq, got)) in q.iter().zip(&out).enumerate() {
        let [index, dim, seed, kind] = *qq;
        let kinds = [
            SamplerKind::Sobol,
            SamplerKind::Independent,
            SamplerKind::PaddedSobol,
        ];
        let want: [u32; 4] = match kind {
            3 => [pixel_seed(index, variant.seed), 0, 0, 0],
            4..=6 => Sampler {
                kind: kinds[kind as usize - 4],
                seed,
            }
            .get4(index, dim)
            .map(f32::to_bits),
            _ => [
                Sampler {
                    kind: kinds[kind as usize],
                    seed,
                }
                .get(index, dim)
                .to_bits(),
                0,
                0,
                0,
            ],
        };
        if want != *got {
            bad.push(format!("#{k} (index {index}, dim {dim}, seed {seed:#x}, kind {kind}): cpu {want:08x?} gpu {got:08x?}"));
        }
    }
    assert!(
        bad.is_empty(),
        "{} of {} differ, e.g.\n{}",
        bad.len(),
        q.len(),
        bad[..bad.len().min(10)].join("\n")
    );
}
