//! What the device's float arithmetic does, probed once per upload: whether `fma` is fused
//! (one rounding) and whether `a / b` and `1 / b` are correctly rounded. WGSL leaves both
//! to the driver (Vulkan allows 2.5 ULP for a division; lavapipe divides exactly but does
//! not fuse `fma`, NVIDIA fuses but divides approximately). The kernels need the CPU's
//! correctly rounded reciprocals and quotients in the triangle test to return the same
//! hits; `frame.wgsl`'s `rcp_rn` / `div_rn` use the answer (module `float_caps`).

use rayflow_pipeline::gpu::{run_probe, GpuContext, GpuError, Probe};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FloatCaps {
    /// `fma(a, b, c)` rounds once.
    pub fma_fused: bool,
    /// `a / b` and `1.0 / b` are correctly rounded on a few thousand random operands.
    pub div_exact: bool,
}

impl FloatCaps {
    /// Assumed without a probe: exact division (plain `/`), no fused `fma`.
    pub const ASSUMED: FloatCaps = FloatCaps {
        fma_fused: false,
        div_exact: true,
    };

    pub fn wgsl(&self) -> String {
        format!(
            "// float_caps: probed on the device (kernels/src/gpu/float_caps.rs)\nconst FMA_FUSED: bool = {};\nconst DIV_EXACT: bool = {};\n",
            self.fma_fused, self.div_exact
        )
    }
}

const PROBE: &str = r#"
@group(0) @binding(0) var<storage, read> input: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> output: array<vec4<f32>>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&input) { return; }
    let q = input[i];
    output[i] = vec4<f32>(q.x / q.y, 1.0 / q.y, fma(q.x, q.z, q.w), q.z / q.x);
}
"#;

/// Run the probe on `ctx`: 4096 cases, fewer where a storage binding holds fewer (a device
/// opened with its binding lowered for a test).
pub fn probe(ctx: &GpuContext) -> Result<FloatCaps, GpuError> {
    // Row 0: fma(1 + 2^-12, 1 + 2^-12, -(1 + 2^-11)) = 2^-24 fused, 0 when the product is
    // rounded first (1 + 2^-11 + 2^-24 ties to even 1 + 2^-11).
    let e = 1.0f32 + f32::from_bits(0x3980_0000); // 1 + 2^-12
    let mut q: Vec<[f32; 4]> = vec![[e, 3.0, e, -(1.0 + f32::from_bits(0x3a00_0000))]];
    let mut s = 0x9e37_79b9u32;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        let m = (s >> 9) as f32 / (1u32 << 23) as f32; // [0, 1)
        let ex = ((s & 0xf) as i32) - 8;
        (1.0 + m) * 2f32.powi(ex) * if s & 0x10 != 0 { -1.0 } else { 1.0 }
    };
    let cases = (ctx.limits.max_storage_buffer_binding_size / 16).clamp(1, 4096);
    for _ in 1..cases {
        q.push([next(), next(), next(), 0.0]);
    }
    let out = run_probe(
        ctx,
        &Probe {
            source: PROBE.to_string(),
            entry: "main",
            inputs: vec![bytemuck::cast_slice(&q).to_vec()],
            output_bytes: q.len() as u64 * 16,
            workgroups: (q.len() as u32).div_ceil(64),
            resources: None,
        },
    )?;
    let out: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&out);
    let fma_fused = out[0][2] == f32::from_bits(0x3380_0000); // 2^-24
    let div_exact = q.iter().zip(&out).skip(1).all(|(a, g)| {
        (a[0] / a[1]).to_bits() == g[0].to_bits()
            && (1.0 / a[1]).to_bits() == g[1].to_bits()
            && (a[2] / a[0]).to_bits() == g[3].to_bits()
    });
    Ok(FloatCaps {
        fma_fused,
        div_exact,
    })
}
