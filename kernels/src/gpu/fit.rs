//! Whether a scene's tables fit a device, from the scene's size alone: checked before the
//! scene is generated (a `stress:big:N` scene's size is known from its name) or its accel
//! built, so a scene that cannot fit stops at once with the error an upload would give.
//!
//! The estimate is a lower bound: the triangle tables are exact (one element per triangle;
//! the kd-tree's references are at least one per triangle), the node words and the light
//! BVH's interior records are left out where the build decides them. So a scene refused
//! here is refused by the upload too, and the upload checks the exact tables the same way.

use rayflow_pipeline::gpu::{GpuContext, GpuError};
use rayflow_scenes::SceneSize;

use super::pages::{PagePlan, TABLES};

/// Storage buffers a render's stages bind beside the scene's tables, at the least: a word
/// arena and a vec4 arena of slot columns, and the counters.
pub const SLOT_BUFFERS_MIN: u32 = 3;

/// What a device offers the scene's tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DeviceFit {
    /// The largest page: `max_storage_buffer_binding_size`, or `max_buffer_size` if smaller.
    pub page_bytes: u64,
    /// The limit `page_bytes` is.
    pub page_limit: &'static str,
    /// `max_storage_buffers_per_shader_stage`.
    pub max_storage_buffers: u32,
    /// `max_bindings_per_bind_group`: the pages' binding numbers stay below it.
    pub max_bindings: u32,
    /// The largest device-local memory heap, where the adapter reports one.
    pub device_memory: Option<u64>,
}

impl DeviceFit {
    pub fn of(ctx: &GpuContext) -> DeviceFit {
        DeviceFit::from_limits(&ctx.limits, ctx.device_memory)
    }

    pub fn from_limits(limits: &wgpu::Limits, device_memory: Option<u64>) -> DeviceFit {
        let (page_bytes, page_limit) =
            if limits.max_buffer_size < limits.max_storage_buffer_binding_size {
                (limits.max_buffer_size, "max_buffer_size")
            } else {
                (
                    limits.max_storage_buffer_binding_size,
                    "max_storage_buffer_binding_size",
                )
            };
        DeviceFit {
            page_bytes,
            page_limit,
            max_storage_buffers: limits.max_storage_buffers_per_shader_stage,
            max_bindings: limits.max_bindings_per_bind_group,
            device_memory,
        }
    }
}

/// The tables' element counts ([`TABLES`] order) a scene of `size` needs at the least, in
/// any layout (a scene with instances: the two-level walk, its meshes' triangles once).
pub fn lower_bound_lens(size: &SceneSize) -> [u64; 5] {
    let tris = if size.instances > 0 {
        size.mesh_triangles
    } else {
        size.triangles
    };
    // Two-level: seven words per instance record before the meshes' nodes.
    let nodes = 7 * size.instances;
    [
        nodes,
        tris,
        size.triangles,
        size.materials,
        size.emissive_triangles + size.point_lights,
    ]
}

/// Bytes in the unit that reads best: `2 GiB`, `8.9 GiB`, `92 MiB`, `1.5 MiB`, `4 KiB`,
/// `80 bytes` (a whole number of the unit, or one decimal below 10 of it).
pub fn size_text(b: u64) -> String {
    let (unit, name) = match b {
        _ if b >= 1 << 30 => (1u64 << 30, "GiB"),
        _ if b >= 1 << 20 => (1 << 20, "MiB"),
        _ if b >= 1 << 10 => (1 << 10, "KiB"),
        _ => return format!("{b} bytes"),
    };
    let x = b as f64 / unit as f64;
    if b.is_multiple_of(unit) || x >= 10.0 {
        format!("{x:.0} {name}")
    } else {
        format!("{x:.1} {name}")
    }
}

/// The pages of tables of `lens` elements on `fit`, or the error naming the table that
/// cannot fit, what it needs and the adapter's limit. `at_least`: the counts are a lower
/// bound (the message says so).
pub fn check(
    scene: &str,
    lens: [u64; 5],
    fit: &DeviceFit,
    at_least: bool,
) -> Result<PagePlan, GpuError> {
    let plan = PagePlan::new(lens, fit.page_bytes).map_err(|e| match e {
        GpuError::SceneTooLarge(m) => {
            GpuError::SceneTooLarge(format!("scene '{scene}' cannot fit the GPU: {m}"))
        }
        e => e,
    })?;
    let (needs, need) = if at_least {
        ("needs at least", "need at least")
    } else {
        ("needs", "need")
    };
    // The table of the most bytes names the shortfall.
    let (t, tp) = plan
        .tables
        .iter()
        .enumerate()
        .max_by_key(|(t, tp)| tp.len * TABLES[*t].elem_bytes)
        .expect("five tables");
    let spec = &TABLES[t];
    let bytes = tp.len * spec.elem_bytes;
    let buffers = plan.storage_buffers();
    if buffers + SLOT_BUFFERS_MIN > fit.max_storage_buffers {
        return Err(GpuError::SceneTooLarge(format!(
            "scene '{scene}' cannot fit the GPU: table '{}' {needs} {} ({} elements of {} bytes), \
             {} pages of the adapter's storage binding of {} ({}); \
             the scene's tables need {buffers} storage buffers, and with the slots' {SLOT_BUFFERS_MIN} \
             that is more than the adapter's max_storage_buffers_per_shader_stage = {}",
            spec.label,
            size_text(bytes),
            tp.len,
            spec.elem_bytes,
            tp.pages,
            size_text(fit.page_bytes),
            fit.page_limit,
            fit.max_storage_buffers
        )));
    }
    // Bindings 0..7 are the scene's own; a table's later pages follow.
    let bindings = super::pages::FIRST_EXTRA_BINDING + buffers - TABLES.len() as u32;
    if bindings > fit.max_bindings {
        return Err(GpuError::SceneTooLarge(format!(
            "scene '{scene}' cannot fit the GPU: table '{}' {needs} {} ({} elements of {} bytes), \
             {} pages of the adapter's storage binding of {} ({}); the scene's tables need \
             {bindings} bindings in their group, more than the adapter's \
             max_bindings_per_bind_group = {}",
            spec.label,
            size_text(bytes),
            tp.len,
            spec.elem_bytes,
            tp.pages,
            size_text(fit.page_bytes),
            fit.page_limit,
            fit.max_bindings
        )));
    }
    if let Some(mem) = fit.device_memory {
        let total = plan.bytes();
        if total > mem {
            return Err(GpuError::SceneTooLarge(format!(
                "scene '{scene}' cannot fit the GPU: its tables {need} {} of device memory \
                 (table '{}' {}), more than the adapter's {} of device-local memory",
                size_text(total),
                spec.label,
                size_text(bytes),
                size_text(mem)
            )));
        }
    }
    Ok(plan)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn big(n: u64) -> SceneSize {
        SceneSize {
            triangles: n,
            emissive_triangles: 2,
            materials: 8,
            ..Default::default()
        }
    }

    const H100: DeviceFit = DeviceFit {
        page_bytes: 2 << 30,
        page_limit: "max_storage_buffer_binding_size",
        max_storage_buffers: 1 << 19,
        max_bindings: 1000,
        device_memory: Some(80 << 30),
    };

    #[test]
    fn sizes_read_in_their_unit() {
        let t = [
            80,
            4096,
            1_560_000,
            1 << 20,
            96_000_000,
            9_600_000_000,
            2 << 30,
        ];
        assert_eq!(
            t.map(size_text),
            ["80 bytes", "4 KiB", "1.5 MiB", "1 MiB", "92 MiB", "8.9 GiB", "2 GiB"]
        );
    }

    #[test]
    fn a_hundred_million_triangles_fit_an_h100_in_pages() {
        let plan = check("big", lower_bound_lens(&big(100_000_000)), &H100, true).unwrap();
        assert!(plan.tables[2].pages > 1 && plan.storage_buffers() < 32);
    }

    #[test]
    fn too_many_pages_or_too_little_memory_name_the_table_and_the_limit() {
        let lavapipe = DeviceFit {
            page_bytes: 1 << 20,
            page_limit: "max_storage_buffer_binding_size",
            max_storage_buffers: 32,
            max_bindings: 1000,
            device_memory: None,
        };
        let lens = lower_bound_lens(&big(1_000_000));
        let e = check("stress:big:1000000", lens, &lavapipe, true)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("scene 'stress:big:1000000' cannot fit the GPU: table 'triangles' needs at least 92 MiB")
                && e.contains("123 pages of the adapter's storage binding of 1 MiB")
                && e.contains("max_storage_buffers_per_shader_stage = 32"),
            "{e}"
        );
        // An H100 opened with 4 MiB bindings: 2,289 pages, more bindings than a group has.
        let e = check(
            "s",
            lower_bound_lens(&big(100_000_000)),
            &DeviceFit {
                page_bytes: 4 << 20,
                ..H100
            },
            true,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("bindings in their group, more than the adapter's max_bindings_per_bind_group = 1000"), "{e}");
        let small = DeviceFit {
            device_memory: Some(1 << 30),
            ..H100
        };
        let lens = lower_bound_lens(&big(10_000_000));
        let e = check("s", lens, &small, false).unwrap_err().to_string();
        assert!(
            e.contains("its tables need 1.3 GiB of device memory (table 'triangles' 916 MiB), more than the adapter's 1 GiB of device-local memory"),
            "{e}"
        );
    }
}
