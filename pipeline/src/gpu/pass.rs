//! A compute pass outside a stage graph (the cache build's kernels over the G-buffer, its
//! miss lookups, the tile statistics, the ray-set tracer's kernels): one WGSL entry point whose own resources are the
//! buffers its module declares at group 0. The declaration is the WGSL: the pass reads its
//! bindings (name, read / read-write storage or uniform) from the module naga parsed, lays
//! out group 0 from them, and binds buffers by those names, so a kernel's Rust side cannot
//! drift from what its shader reads and writes. Groups from 1 on are shared with other
//! kernels (the cache's tables) and are laid out by the caller.

use std::sync::Arc;

use wgpu::naga;

use super::compose::{validate_wgsl, Composed};
use super::executor::{create_pipeline_with, encode_dispatch, BindKind};
use super::spirv::{create_pipeline_spirv, SpirvOptions};
use super::{GpuContext, GpuError};

/// How a pass's pipeline is created. The default: checked shader modules, workgroup
/// memory zero-initialised, every variable as WGSL initialises it.
#[derive(Clone, Copy, Debug, Default)]
pub struct PassOptions<'a> {
    /// Shader modules without runtime bounds checks.
    pub trusted: bool,
    /// Workgroup memory left uninitialised (a kernel that writes every workgroup word
    /// before it reads it).
    pub uninit_workgroup: bool,
    /// Private variables left without WGSL's zero fill: the module then goes to the driver
    /// as SPIR-V with their initialisers removed (spirv.rs), which needs the adapter's
    /// SPIR-V passthrough.
    pub uninitialised: &'a [&'a str],
}

impl PassOptions<'_> {
    fn create(
        &self,
        ctx: &GpuContext,
        label: &str,
        composed: &Composed,
        entry: &str,
        layout: &wgpu::PipelineLayout,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        let (source, zero_workgroup) = (&composed.source, !self.uninit_workgroup);
        if self.uninitialised.is_empty() {
            return create_pipeline_with(
                ctx,
                label,
                source,
                entry,
                layout,
                self.trusted,
                zero_workgroup,
            );
        }
        let o = SpirvOptions {
            trusted: self.trusted,
            zero_initialize_workgroup_memory: zero_workgroup,
            uninitialised: self.uninitialised,
        };
        create_pipeline_spirv(ctx, label, source, entry, layout, &o)
    }
}

/// One resource of a pass's group 0, as its WGSL declares it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PassBinding {
    pub binding: u32,
    pub name: String,
    pub kind: BindKind,
}

/// The group-0 buffers `module` declares, in binding order: `var<storage, read>` is
/// [`BindKind::StorageRead`], `var<storage, read_write>` [`BindKind::StorageReadWrite`],
/// `var<uniform>` [`BindKind::Uniform`]. A texture or sampler at group 0 is an error: a pass
/// binds buffers only.
pub fn pass_bindings(module: &naga::Module) -> Result<Vec<PassBinding>, String> {
    let mut out = Vec::new();
    for (_, var) in module.global_variables.iter() {
        let Some(rb) = &var.binding else { continue };
        if rb.group != 0 {
            continue;
        }
        let name = var.name.clone().unwrap_or_default();
        let kind = match var.space {
            naga::AddressSpace::Storage { access } => {
                if access.contains(naga::StorageAccess::STORE) {
                    BindKind::StorageReadWrite
                } else {
                    BindKind::StorageRead
                }
            }
            naga::AddressSpace::Uniform => BindKind::Uniform,
            other => {
                return Err(format!(
                    "{name} at group 0 binding {} is {other:?}: a pass binds buffers only",
                    rb.binding
                ))
            }
        };
        out.push(PassBinding {
            binding: rb.binding,
            name,
            kind,
        });
    }
    out.sort_by_key(|b| b.binding);
    Ok(out)
}

/// A compiled compute pass: its pipeline, its group-0 layout (from its WGSL) and the
/// workgroup size of its entry point.
pub struct ComputePass {
    ctx: Arc<GpuContext>,
    label: String,
    pipeline: wgpu::ComputePipeline,
    bindings: Vec<PassBinding>,
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    workgroup_size: u32,
}

impl ComputePass {
    /// Compile entry point `entry` of `composed`. Group 0 is laid out from the module's own
    /// bindings; `shared[i]` is the layout of group i + 1.
    pub fn new(
        ctx: Arc<GpuContext>,
        label: &str,
        composed: &Composed,
        entry: &str,
        shared: &[&wgpu::BindGroupLayout],
    ) -> Result<ComputePass, GpuError> {
        Self::with_options(ctx, label, composed, entry, shared, &PassOptions::default())
    }

    /// [`new`](Self::new), its pipeline created with `options`.
    pub fn with_options(
        ctx: Arc<GpuContext>,
        label: &str,
        composed: &Composed,
        entry: &str,
        shared: &[&wgpu::BindGroupLayout],
        options: &PassOptions<'_>,
    ) -> Result<ComputePass, GpuError> {
        let shader_error = |msg: String| GpuError::Shader {
            stage: label.into(),
            msg,
        };
        let module = validate_wgsl(composed).map_err(shader_error)?;
        let bindings = pass_bindings(&module).map_err(shader_error)?;
        let workgroup_size = module
            .entry_points
            .iter()
            .find(|e| e.name == entry)
            .map(|e| e.workgroup_size.iter().product::<u32>().max(1))
            .ok_or_else(|| shader_error(format!("no entry point {entry}")))?;
        let entries: Vec<wgpu::BindGroupLayoutEntry> = bindings
            .iter()
            .map(|b| layout_entry(b.binding, b.kind))
            .collect();
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &entries,
            });
        let mut groups = vec![Some(&layout)];
        groups.extend(shared.iter().map(|l| Some(*l)));
        let pipeline_layout = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &groups,
                immediate_size: 0,
            });
        let pipeline = options.create(&ctx, label, composed, entry, &pipeline_layout)?;
        Ok(ComputePass {
            ctx,
            label: label.into(),
            pipeline,
            bindings,
            layout,
            pipeline_layout,
            workgroup_size,
        })
    }

    /// Compile another entry point or module for the same groups (a lookup kernel
    /// recompiled for another cache structure): its group 0 must declare the same bindings.
    pub fn recompile(&mut self, composed: &Composed, entry: &str) -> Result<(), GpuError> {
        let module = validate_wgsl(composed).map_err(|msg| GpuError::Shader {
            stage: self.label.clone(),
            msg,
        })?;
        let bindings = pass_bindings(&module).map_err(GpuError::Other)?;
        if bindings != self.bindings {
            return Err(GpuError::Other(format!(
                "{}: the recompiled kernel declares other bindings",
                self.label
            )));
        }
        let options = PassOptions::default();
        self.pipeline = options.create(
            &self.ctx,
            &self.label,
            composed,
            entry,
            &self.pipeline_layout,
        )?;
        Ok(())
    }

    /// The pass's group 0 over `buffers`, each named as the WGSL names its binding: every
    /// binding once, and nothing the pass does not declare.
    pub fn bind(&self, buffers: &[(&str, &wgpu::Buffer)]) -> Result<wgpu::BindGroup, GpuError> {
        if let Some((name, _)) = buffers
            .iter()
            .find(|(n, _)| !self.bindings.iter().any(|b| b.name == *n))
        {
            return Err(GpuError::Other(format!(
                "{}: no binding {name} (the pass binds {})",
                self.label,
                self.binding_names()
            )));
        }
        let mut entries = Vec::with_capacity(self.bindings.len());
        for b in &self.bindings {
            let mut given = buffers.iter().filter(|(n, _)| *n == b.name);
            let (Some((_, buffer)), None) = (given.next(), given.next()) else {
                return Err(GpuError::Other(format!(
                    "{}: binding {} must be given once (the pass binds {})",
                    self.label,
                    b.name,
                    self.binding_names()
                )));
            };
            entries.push(wgpu::BindGroupEntry {
                binding: b.binding,
                resource: buffer.as_entire_binding(),
            });
        }
        Ok(self
            .ctx
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&self.label),
                layout: &self.layout,
                entries: &entries,
            }))
    }

    /// The pass's bindings, as its WGSL declares them.
    pub fn bindings(&self) -> &[PassBinding] {
        &self.bindings
    }

    fn binding_names(&self) -> String {
        let names: Vec<&str> = self.bindings.iter().map(|b| b.name.as_str()).collect();
        names.join(", ")
    }

    /// Workgroups for `threads` threads (at least one, at most the adapter's limit: the
    /// kernels loop over what is left with a grid stride).
    pub fn workgroups(&self, threads: u32) -> u32 {
        threads
            .div_ceil(self.workgroup_size)
            .clamp(1, self.ctx.limits.max_compute_workgroups_per_dimension)
    }

    /// Encode the pass over `workgroups` workgroups with `groups[i]` at group i (group 0
    /// from [`Self::bind`]).
    pub fn encode(
        &self,
        enc: &mut wgpu::CommandEncoder,
        groups: &[&wgpu::BindGroup],
        workgroups: u32,
    ) {
        encode_dispatch(enc, &self.label, &self.pipeline, groups, workgroups);
    }

    /// Set the pass's pipeline and `groups` (group 0 from [`Self::bind`]) on `pass`, a
    /// compute pass the caller has open (several kernels timed as one, dispatches whose
    /// sizes a kernel before them wrote): the caller dispatches.
    pub fn set_on(&self, pass: &mut wgpu::ComputePass<'_>, groups: &[&wgpu::BindGroup]) {
        pass.set_pipeline(&self.pipeline);
        for (i, g) in groups.iter().enumerate() {
            pass.set_bind_group(i as u32, *g, &[]);
        }
    }
}

fn layout_entry(binding: u32, kind: BindKind) -> wgpu::BindGroupLayoutEntry {
    let ty = match kind {
        BindKind::StorageRead => wgpu::BufferBindingType::Storage { read_only: true },
        BindKind::StorageReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
        BindKind::Uniform => wgpu::BufferBindingType::Uniform,
    };
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::ShaderLibrary;

    #[test]
    fn bindings_come_from_the_wgsl() {
        let src = "@group(0) @binding(2) var<uniform> p: vec4<u32>;\n\
                   @group(0) @binding(0) var<storage, read> a: array<u32>;\n\
                   @group(0) @binding(1) var<storage, read_write> b: array<u32>;\n\
                   @group(1) @binding(0) var<storage, read> shared_words: array<u32>;\n\
                   @compute @workgroup_size(64) fn main(@builtin(global_invocation_id) g: vec3<u32>) {\n\
                   b[g.x] = a[g.x] + p.x + shared_words[0];\n}\n";
        let composed = ShaderLibrary::new()
            .compose_source("test", src, &[])
            .unwrap();
        let module = validate_wgsl(&composed).unwrap();
        let got = pass_bindings(&module).unwrap();
        let want = [
            (0, "a", BindKind::StorageRead),
            (1, "b", BindKind::StorageReadWrite),
            (2, "p", BindKind::Uniform),
        ];
        assert_eq!(got.len(), want.len());
        for (g, (binding, name, kind)) in got.iter().zip(want) {
            assert_eq!((g.binding, g.name.as_str(), g.kind), (binding, name, kind));
        }
    }
}
