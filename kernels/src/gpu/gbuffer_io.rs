//! The cache build's G-buffer between the GPU passes and the host, kept small.
//!
//! Placement on the host needs each pixel's position, footprint and shading normal and
//! whether a record may sit there; the gathers need, at their records only, the geometric
//! normal and the triangle scale too. Reading all four G-buffer columns back (52 B a pixel,
//! 41 MB at 1024×768) and unpacking them took 7 ms of a 49 ms teapot build on an H100 host.
//! So:
//! - [`USABLE_WGSL`] turns the material column into one bit per pixel on the GPU (a
//!   material of a diffuse or glossy kind), so the host reads position and shading normal
//!   (32 B a pixel) and the bits, and the miss lookups use the same bits where they are;
//! - [`PLACE_WGSL`] is the placement quadtree (`rayflow_gi::cache::place`, one thread per
//!   initial quad, the same stack walk), which marks its candidates in one bit per pixel:
//!   so only the bits come back, not the G-buffer (32 B a pixel, which with its unpacking
//!   took 3.3 ms of a teapot build on an H200 host, and the quadtree 1.3 ms more);
//! - [`FILL_WGSL`] copies the gather records' position, shading and geometric normals from
//!   the G-buffer columns into the gather pass's `gather_points` columns, on the GPU, so
//!   the G-buffer never leaves it (the records' points come back with their irradiance).
//!
//! Each is a [`ComputePass`] declared by its WGSL. The CPU twins: `gbuffer::usable_material`,
//! `gi::cache::place`, `GBuffer::gather_point`; tests/gpu_cache.rs checks that each kernel
//! agrees with the CPU.

use bytemuck::{Pod, Zeroable};
use rayflow_pipeline::gpu::pass::ComputePass;
use rayflow_pipeline::gpu::{GpuContext, GpuError};

use super::cache::ColumnRef;

/// One bit per pixel, set where the pixel's material may hold a record.
pub const USABLE_WGSL: &str = include_str!("../gbuffer_usable.wgsl");

/// Gather point r = G-buffer pixel `fill_pixels[r]`: position (w: footprint), shading normal,
/// geometric normal (w: triangle scale), written as three runs of `count` vec4s.
pub const FILL_WGSL: &str = include_str!("../gather_points.wgsl");

pub use rayflow_gi::cache::placement::PLACE_WGSL;

/// `PlaceParams` of [`PLACE_WGSL`].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuPlaceParams {
    pub width: u32,
    pub height: u32,
    pub quad_size: u32,
    pub min_size: u32,
    pub position_threshold: f32,
    pub normal_threshold: f32,
    pub position_base: u32,
    pub normal_base: u32,
}

/// `UsableParams` of [`USABLE_WGSL`].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuUsableParams {
    pub pixels: u32,
    /// First element of the material column in its u32 arena.
    pub material_base: u32,
    /// Entries of `usable_kinds`.
    pub materials: u32,
    pub _p0: u32,
}

/// `FillParams` of [`FILL_WGSL`].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuFillParams {
    pub count: u32,
    pub position_base: u32,
    pub shading_base: u32,
    pub geo_base: u32,
}

/// The G-buffer columns the kernels read (vec4 arenas, and the material's u32 arena).
pub struct GBufferColumns<'a> {
    pub position: ColumnRef<'a>,
    pub shading_normal: ColumnRef<'a>,
    pub geo_normal: ColumnRef<'a>,
    pub material: ColumnRef<'a>,
}

/// The gather pass's `gather_points` columns the fill copies into (vec4 arenas; bytes).
pub struct GatherPointColumns<'a> {
    pub position: (&'a wgpu::Buffer, u64),
    pub shading_normal: (&'a wgpu::Buffer, u64),
    pub geo_normal: (&'a wgpu::Buffer, u64),
}

fn base(c: ColumnRef<'_>, what: &str) -> Result<u32, GpuError> {
    u32::try_from(c.1)
        .map_err(|_| GpuError::Other(format!("the G-buffer {what} column starts past 2^32")))
}

/// The pass of `source`'s entry point `entry`, composed with the kernels' library.
fn pass(
    ctx: &std::sync::Arc<GpuContext>,
    label: &str,
    source: &str,
    entry: &str,
) -> Result<ComputePass, GpuError> {
    let composed = super::library()
        .compose_source(label, source, &[])
        .map_err(GpuError::Other)?;
    ComputePass::new(ctx.clone(), label, &composed, entry, &[])
}

/// The three kernels over one G-buffer and one gather pass (usable bits, placement, gather
/// points), bound once at set-up.
pub struct GBufferIo {
    ctx: std::sync::Arc<GpuContext>,
    pixels: usize,
    usable_pass: ComputePass,
    usable_group: wgpu::BindGroup,
    /// One bit per pixel (STORAGE | COPY_SRC): read back, and bound by the miss lookups.
    pub usable_bits: wgpu::Buffer,
    place_pass: ComputePass,
    place_group: wgpu::BindGroup,
    /// One bit per pixel: the placement's candidates.
    chosen_bits: wgpu::Buffer,
    /// Initial quads (one placement thread each).
    quads: u32,
    fill_pass: ComputePass,
    fill_group: wgpu::BindGroup,
    fill_pixels: wgpu::Buffer,
    fill_out: wgpu::Buffer,
    fill_params: wgpu::Buffer,
    /// Records one fill takes at most.
    capacity: usize,
    targets: [(wgpu::Buffer, u64); 3],
    _buffers: [wgpu::Buffer; 3],
}

impl GBufferIo {
    /// Compile and bind the kernels for a `width`×`height` G-buffer: `usable_kinds[m]` says
    /// whether material m may hold a record; `placement` is the quadtree's; a fill takes at
    /// most `capacity` records.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: std::sync::Arc<GpuContext>,
        width: u32,
        height: u32,
        gbuffer: &GBufferColumns<'_>,
        usable_kinds: &[bool],
        placement: &rayflow_gi::cache::PlacementParams,
        gather: &GatherPointColumns<'_>,
        capacity: usize,
    ) -> Result<GBufferIo, GpuError> {
        use wgpu::BufferUsages as U;
        let pixels = width as usize * height as usize;
        let size = placement.quad_size.max(1);
        let min = placement.min_size.clamp(1, size);
        // The kernel's stack holds 21 levels (see PLACE_WGSL).
        if (size as u64) > (min as u64) << 20 {
            return Err(GpuError::Other(format!(
                "a placement quad of {size} pixels halves more than 20 times down to {min}"
            )));
        }
        let usable_pass = pass(&ctx, "cache usable bits", USABLE_WGSL, "usable_bits_main")?;
        let fill_pass = pass(&ctx, "cache gather points", FILL_WGSL, "gather_points_main")?;
        let pixels_u32 = u32::try_from(pixels)
            .map_err(|_| GpuError::Other(format!("{pixels} G-buffer pixels")))?;
        let kinds: Vec<u32> = usable_kinds.iter().map(|&u| u as u32).collect();
        let kinds_buf = ctx.buffer_init(
            "cache usable materials",
            bytemuck::cast_slice(&kinds),
            U::STORAGE,
        )?;
        let usable_params = GpuUsableParams {
            pixels: pixels_u32,
            material_base: base(gbuffer.material, "material")?,
            materials: kinds.len() as u32,
            _p0: 0,
        };
        let usable_params_buf = ctx.buffer_init(
            "cache usable params",
            bytemuck::bytes_of(&usable_params),
            U::UNIFORM,
        )?;
        let usable_bits = ctx.buffer(
            "cache usable bits",
            (pixels.div_ceil(32).max(1) * 4) as u64,
            U::STORAGE | U::COPY_SRC,
        )?;
        let usable_group = usable_pass.bind(&[
            ("usable_materials_of_pixels", gbuffer.material.0),
            ("usable_kinds", &kinds_buf),
            ("usable_bits", &usable_bits),
            ("usable_params", &usable_params_buf),
        ])?;
        let place_pass = pass(&ctx, "cache placement", PLACE_WGSL, "place_main")?;
        let place_params = GpuPlaceParams {
            width,
            height,
            quad_size: size,
            min_size: min,
            position_threshold: placement.position_threshold,
            normal_threshold: placement.normal_threshold,
            position_base: base(gbuffer.position, "position")?,
            normal_base: base(gbuffer.shading_normal, "shading-normal")?,
        };
        let place_params_buf = ctx.buffer_init(
            "cache placement params",
            bytemuck::bytes_of(&place_params),
            U::UNIFORM,
        )?;
        let chosen_bits = ctx.buffer(
            "cache candidate bits",
            (pixels.div_ceil(32).max(1) * 4) as u64,
            U::STORAGE | U::COPY_SRC | U::COPY_DST,
        )?;
        let place_group = place_pass.bind(&[
            ("place_position", gbuffer.position.0),
            ("place_normal", gbuffer.shading_normal.0),
            ("place_usable", &usable_bits),
            ("place_chosen", &chosen_bits),
            ("place_params", &place_params_buf),
        ])?;
        let quads = width.div_ceil(size) * height.div_ceil(size);
        let capacity = capacity.max(1);
        let fill_pixels = ctx.buffer(
            "cache gather pixels",
            (capacity * 4) as u64,
            U::STORAGE | U::COPY_DST,
        )?;
        let fill_out = ctx.buffer(
            "cache gather points",
            (capacity * 3 * 16) as u64,
            U::STORAGE | U::COPY_SRC,
        )?;
        let fill_params = ctx.buffer(
            "cache gather point params",
            std::mem::size_of::<GpuFillParams>() as u64,
            U::UNIFORM | U::COPY_DST,
        )?;
        let fill_group = fill_pass.bind(&[
            ("fill_position", gbuffer.position.0),
            ("fill_shading", gbuffer.shading_normal.0),
            ("fill_geo", gbuffer.geo_normal.0),
            ("fill_pixels", &fill_pixels),
            ("fill_out", &fill_out),
            ("fill_params", &fill_params),
        ])?;
        let fill_bases = GpuFillParams {
            count: 0,
            position_base: base(gbuffer.position, "position")?,
            shading_base: base(gbuffer.shading_normal, "shading-normal")?,
            geo_base: base(gbuffer.geo_normal, "geometric-normal")?,
        };
        ctx.queue
            .write_buffer(&fill_params, 0, bytemuck::bytes_of(&fill_bases));
        Ok(GBufferIo {
            ctx,
            pixels,
            usable_pass,
            usable_group,
            usable_bits,
            place_pass,
            place_group,
            chosen_bits,
            quads,
            fill_pass,
            fill_group,
            fill_pixels,
            fill_out,
            fill_params,
            capacity,
            targets: [
                (gather.position.0.clone(), gather.position.1),
                (gather.shading_normal.0.clone(), gather.shading_normal.1),
                (gather.geo_normal.0.clone(), gather.geo_normal.1),
            ],
            _buffers: [kinds_buf, usable_params_buf, place_params_buf],
        })
    }

    /// Pixels of the G-buffer.
    pub fn pixels(&self) -> usize {
        self.pixels
    }

    /// Submit the usable bits' kernel (after the G-buffer pass, which was submitted first).
    pub fn compute_usable_bits(&self) {
        let words = self.pixels.div_ceil(32) as u32;
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cache usable bits"),
            });
        self.usable_pass.encode(
            &mut enc,
            &[&self.usable_group],
            self.usable_pass.workgroups(words),
        );
        self.ctx.queue.submit([enc.finish()]);
    }

    /// The placement over the G-buffer (after [`Self::compute_usable_bits`]): the record
    /// candidates in pixel order, and the usable pixels' count. Waits for the GPU.
    pub fn place(&self) -> Result<(Vec<u32>, usize), GpuError> {
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cache placement"),
            });
        enc.clear_buffer(&self.chosen_bits, 0, None);
        self.place_pass.encode(
            &mut enc,
            &[&self.place_group],
            self.place_pass.workgroups(self.quads),
        );
        self.ctx.queue.submit([enc.finish()]);
        let words = self.pixels.div_ceil(32) as u64 * 4;
        self.ctx.read_buffers_with(
            &[(&self.chosen_bits, 0, words), (&self.usable_bits, 0, words)],
            |views| {
                let chosen: &[u32] = bytemuck::cast_slice(views[0]);
                let usable: &[u32] = bytemuck::cast_slice(views[1]);
                (
                    set_bits(chosen),
                    usable.iter().map(|w| w.count_ones() as usize).sum(),
                )
            },
        )
    }

    /// Submit the fill of the gather points at G-buffer pixels `pixels` (record r of the
    /// batch = pixel `pixels[r]`) and its copy into the gather pass's columns.
    pub fn fill_gather_points(&self, pixels: &[u32]) -> Result<(), GpuError> {
        let n = pixels.len();
        if n > self.capacity {
            return Err(GpuError::Other(format!(
                "{n} gather points for a fill of {}",
                self.capacity
            )));
        }
        if let Some(&bad) = pixels.iter().find(|&&p| p as usize >= self.pixels) {
            return Err(GpuError::Other(format!(
                "gather point at pixel {bad} of a {}-pixel G-buffer",
                self.pixels
            )));
        }
        if n == 0 {
            return Ok(());
        }
        let q = &self.ctx.queue;
        q.write_buffer(&self.fill_pixels, 0, bytemuck::cast_slice(pixels));
        q.write_buffer(&self.fill_params, 0, bytemuck::bytes_of(&(n as u32)));
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cache gather points"),
            });
        self.fill_pass.encode(
            &mut enc,
            &[&self.fill_group],
            self.fill_pass.workgroups(n as u32),
        );
        let run = (n * 16) as u64;
        for (k, (buffer, offset)) in self.targets.iter().enumerate() {
            enc.copy_buffer_to_buffer(&self.fill_out, k as u64 * run, buffer, *offset, run);
        }
        q.submit([enc.finish()]);
        Ok(())
    }
}

/// The indices of the set bits, ascending (bit i of word w is index 32 w + i).
pub fn set_bits(words: &[u32]) -> Vec<u32> {
    let mut out = Vec::new();
    for (w, &bits) in words.iter().enumerate() {
        let mut b = bits;
        while b != 0 {
            out.push((w as u32) << 5 | b.trailing_zeros());
            b &= b - 1;
        }
    }
    out
}
