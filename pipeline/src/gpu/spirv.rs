//! Compute pipelines from SPIR-V that naga writes from the WGSL here, for the kernels whose
//! WGSL semantics cost them work they do not need: WGSL zero-fills every module-scope
//! `var<private>` when an invocation starts, and a traversal stack that the walk writes
//! before it reads it need not be (the zero-fill is a store per stack word on every
//! invocation). The named variables lose their initialiser; everything else is the module
//! wgpu would have made (naga's Vulkan options: bounds checks and loop bounding unless the
//! shaders are trusted, workgroup memory zeroed or not as asked).
//!
//! The module goes to the driver through `create_shader_module_passthrough`
//! (`Features::PASSTHROUGH_SHADERS`, unsafe): the WGSL was validated by naga first, and the
//! pipeline layout is the caller's, as with WGSL.

use wgpu::naga;

use super::context::GpuContext;
use super::error::GpuError;

/// `spirv` with the initialiser removed from every `OpVariable` whose `OpName` is one of
/// `names` (the module must carry names: naga's `WriterFlags::DEBUG`).
pub fn strip_initialisers(spirv: &mut Vec<u32>, names: &[&str]) {
    const OP_NAME: u32 = 5;
    const OP_VARIABLE: u32 = 59;
    let mut ids = Vec::new();
    let mut i = 5;
    while i < spirv.len() {
        let count = (spirv[i] >> 16) as usize;
        let op = spirv[i] & 0xffff;
        if count == 0 || i + count > spirv.len() {
            return;
        }
        if op == OP_NAME && count >= 3 {
            let bytes: Vec<u8> = spirv[i + 2..i + count]
                .iter()
                .flat_map(|w| w.to_le_bytes())
                .take_while(|&b| b != 0)
                .collect();
            if names.iter().any(|n| n.as_bytes() == bytes.as_slice()) {
                ids.push(spirv[i + 1]);
            }
        }
        i += count;
    }
    let mut out = Vec::with_capacity(spirv.len());
    out.extend_from_slice(&spirv[..5.min(spirv.len())]);
    let mut i = 5;
    while i < spirv.len() {
        let count = (spirv[i] >> 16) as usize;
        let op = spirv[i] & 0xffff;
        if op == OP_VARIABLE && count == 5 && ids.contains(&spirv[i + 2]) {
            // [word count | op, result type, result id, storage class, initialiser]
            out.push((4 << 16) | OP_VARIABLE);
            out.extend_from_slice(&spirv[i + 1..i + 4]);
        } else {
            out.extend_from_slice(&spirv[i..i + count]);
        }
        i += count;
    }
    *spirv = out;
}

/// How [`compute_spirv`] writes a kernel.
#[derive(Clone, Copy, Debug)]
pub struct SpirvOptions<'a> {
    /// No bounds checks, loop bounding or division checks (as `ShaderRuntimeChecks::unchecked`).
    pub trusted: bool,
    pub zero_initialize_workgroup_memory: bool,
    /// Module-scope variables left without initialisers.
    pub uninitialised: &'a [&'a str],
}

/// SPIR-V for `entry` of the WGSL `source`.
pub fn compute_spirv(source: &str, entry: &str, o: &SpirvOptions) -> Result<Vec<u32>, String> {
    let (trusted, zero_initialize_workgroup_memory) =
        (o.trusted, o.zero_initialize_workgroup_memory);
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .map_err(|e| format!("{:?}", e.into_inner()))?;
    use naga::proc::{BoundsCheckPolicies, BoundsCheckPolicy};
    let policy = if trusted {
        BoundsCheckPolicy::Unchecked
    } else {
        BoundsCheckPolicy::Restrict
    };
    let options = naga::back::spv::Options {
        lang_version: (1, 3),
        flags: naga::back::spv::WriterFlags::DEBUG,
        bounds_check_policies: BoundsCheckPolicies {
            index: policy,
            buffer: policy,
            image_load: policy,
            binding_array: BoundsCheckPolicy::Unchecked,
        },
        zero_initialize_workgroup_memory: if zero_initialize_workgroup_memory {
            naga::back::spv::ZeroInitializeWorkgroupMemoryMode::Polyfill
        } else {
            naga::back::spv::ZeroInitializeWorkgroupMemoryMode::None
        },
        force_loop_bounding: !trusted,
        emit_int_div_checks: !trusted,
        use_storage_input_output_16: false,
        ..Default::default()
    };
    let pipeline = naga::back::spv::PipelineOptions {
        shader_stage: naga::ShaderStage::Compute,
        entry_point: entry.to_string(),
    };
    let mut words = naga::back::spv::write_vec(&module, &info, &options, Some(&pipeline))
        .map_err(|e| e.to_string())?;
    strip_initialisers(&mut words, o.uninitialised);
    Ok(words)
}

/// Whether the device takes SPIR-V as it is.
pub fn has_passthrough(ctx: &GpuContext) -> bool {
    ctx.features.contains(wgpu::Features::PASSTHROUGH_SHADERS)
}

/// A compute pipeline from [`compute_spirv`]'s module; an error where the device takes no
/// SPIR-V ([`has_passthrough`]).
pub fn create_pipeline_spirv(
    ctx: &GpuContext,
    label: &str,
    source: &str,
    entry: &str,
    layout: &wgpu::PipelineLayout,
    o: &SpirvOptions,
) -> Result<wgpu::ComputePipeline, GpuError> {
    if !has_passthrough(ctx) {
        return Err(GpuError::Other(format!(
            "{label}: the device takes no SPIR-V (Features::PASSTHROUGH_SHADERS)"
        )));
    }
    let words = compute_spirv(source, entry, o).map_err(|msg| GpuError::Shader {
        stage: label.to_string(),
        msg,
    })?;
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    // SAFETY: the SPIR-V is naga's, from WGSL that naga validated, with wgpu's own bounds
    // checks unless `o.trusted` (the caller's switch, as for create_shader_module_trusted);
    // the variables without initialisers are written before they are read (the caller's
    // contract).
    let module = unsafe {
        ctx.device
            .create_shader_module_passthrough(wgpu::ShaderModuleDescriptorPassthrough {
                label: Some(label),
                entry_points: std::borrow::Cow::Owned(vec![wgpu::PassthroughShaderEntryPoint {
                    name: entry.into(),
                    workgroup_size: (0, 0, 0),
                }]),
                spirv: Some(std::borrow::Cow::Owned(words)),
                ..Default::default()
            })
    };
    let pipeline = super::executor::compute_pipeline(
        ctx,
        label,
        layout,
        &module,
        entry,
        o.zero_initialize_workgroup_memory,
    );
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(GpuError::Shader {
            stage: label.to_string(),
            msg: e.to_string(),
        });
    }
    Ok(pipeline)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_private_array_loses_its_initialiser_and_nothing_else() {
        let src = "var<private> keep: array<u32, 4>;\n\
                   var<private> stack: array<u32, 4>;\n\
                   @group(0) @binding(0) var<storage, read_write> out: array<u32>;\n\
                   @compute @workgroup_size(1) fn main(@builtin(global_invocation_id) g: vec3<u32>) {\n\
                   stack[g.x & 3u] = g.x; keep[0] = 1u; out[g.x] = stack[g.x & 3u] + keep[(g.x + 1u) & 3u];\n}\n";
        let o = |uninitialised| SpirvOptions {
            trusted: false,
            zero_initialize_workgroup_memory: true,
            uninitialised,
        };
        let with = compute_spirv(src, "main", &o(&[])).unwrap();
        let without = compute_spirv(src, "main", &o(&["stack"])).unwrap();
        // Exactly one OpVariable lost exactly one word.
        assert_eq!(with.len(), without.len() + 1);
        let vars = |w: &[u32]| {
            let mut i = 5;
            let mut v = Vec::new();
            while i < w.len() {
                let n = (w[i] >> 16) as usize;
                if w[i] & 0xffff == 59 {
                    v.push(n);
                }
                i += n;
            }
            v
        };
        let (a, b) = (vars(&with), vars(&without));
        assert_eq!(a.len(), b.len());
        assert_eq!(
            a.iter().filter(|&&n| n == 5).count(),
            b.iter().filter(|&&n| n == 5).count() + 1
        );
    }
}
