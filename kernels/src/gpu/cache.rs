//! The irradiance cache on the GPU: the records, the lookup structure and its parameters
//! flattened into words that cache_lookup.wgsl reads from `bvh_nodes` (group 1 binding 2)
//! after the accel layout's node words; the parameters ([`GpuCacheParams`]) are the last
//! [`PARAM_WORDS`] words of the buffer, so a shader finds them from `arrayLength`.
//!
//! (Why no bindings of their own: on lavapipe, Mesa 22.3, a render stage that touched a
//! tenth storage buffer or a uniform at group 1 binding 7 aborted with "stack smashing
//! detected" inside the driver; with no new binding the render's group 1 is unchanged.)
//!
//! Words (vec4<u32> each), from `params.records_base`: each [`Record`] as its nine vec4s
//! (the layout of cache_lookup.wgsl's `CacheRecord`); then, from `params.index_base`, the
//! structure's own words as its registry entry lays them out ([`crate::lookups`]) and, from
//! `index_base + items_base`, the record indices they point at, four to a word. A shader
//! that reads them is compiled for the cache's structure (module `cache_walk`).

use bytemuck::{Pod, Zeroable};
use rayflow_gi::cache::{IrradianceCache, LookupKind, Record};
use rayflow_pipeline::gpu::pass::ComputePass;
use rayflow_pipeline::gpu::{Composed, GpuContext, GpuError};

/// vec4 words per record.
pub const RECORD_WORDS: usize = std::mem::size_of::<Record>() / 16;

/// Group-1 binding the cache's words live in (`bvh_nodes`, scene.wgsl).
pub const CACHE_WORDS_BINDING: u32 = 2;
/// vec4 words of [`GpuCacheParams`] at the end of the words.
pub const PARAM_WORDS: usize = std::mem::size_of::<GpuCacheParams>() / 16;

/// The lookup's parameters (the last words). Mirrors `CacheParams` of cache_lookup.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuCacheParams {
    pub num_records: u32,
    pub accuracy: f32,
    pub behind_tolerance: f32,
    /// Record indices: from word `index_base + items_base`.
    pub items_base: u32,
    /// First word of the records in `bvh_nodes`.
    pub records_base: u32,
    /// First word of the structure's words in `bvh_nodes`.
    pub index_base: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

/// The cache as the GPU reads it.
pub struct CacheTables {
    /// The structure, whose walk the shaders that read the tables are compiled with.
    pub lookup: LookupKind,
    pub params: GpuCacheParams,
    pub records: Vec<Record>,
    pub index: Vec<[u32; 4]>,
}

fn pack_items(index: &mut Vec<[u32; 4]>, items: &[u32]) {
    for c in items.chunks(4) {
        let mut w = [0u32; 4];
        w[..c.len()].copy_from_slice(c);
        index.push(w);
    }
}

impl CacheTables {
    pub fn build(cache: &IrradianceCache) -> CacheTables {
        let lookup = cache.kind();
        let mut params = GpuCacheParams {
            num_records: cache.records.len() as u32,
            accuracy: cache.params.accuracy,
            behind_tolerance: cache.params.behind_tolerance,
            ..Zeroable::zeroed()
        };
        let t = (crate::lookups::entry(lookup).tables)(cache.index.as_ref());
        let mut index = t.words;
        params.items_base = index.len() as u32;
        pack_items(&mut index, &t.items);
        // wgpu buffers may not be empty.
        if index.is_empty() {
            index.push([0; 4]);
        }
        let mut records = cache.records.clone();
        if records.is_empty() {
            records.push(Record::zeroed());
        }
        CacheTables {
            lookup,
            params,
            records,
            index,
        }
    }

    /// Bytes of the tables on the GPU.
    pub fn bytes(&self) -> u64 {
        (std::mem::size_of::<GpuCacheParams>()
            + self.records.len() * std::mem::size_of::<Record>()
            + self.index.len() * 16) as u64
    }

    /// The words for a buffer where they start at word `base`: records, the structure,
    /// then the parameters.
    pub fn words_at(&self, base: u32) -> Vec<[u32; 4]> {
        let mut w: Vec<[u32; 4]> = bytemuck::cast_slice(&self.records).to_vec();
        w.extend_from_slice(&self.index);
        let p = self.params_at(base);
        w.extend_from_slice(bytemuck::cast_slice(bytemuck::bytes_of(&p)));
        w
    }

    /// The parameters for words that start at word `base` of `bvh_nodes`.
    pub fn params_at(&self, base: u32) -> GpuCacheParams {
        GpuCacheParams {
            records_base: base,
            index_base: base + (self.records.len() * RECORD_WORDS) as u32,
            ..self.params
        }
    }

    /// Upload the scene's tables with the cache's words after the accel's node words; the
    /// library's `cache_walk` walks this cache's structure.
    pub fn upload_with_scene(
        &self,
        ctx: &GpuContext,
        scene: &super::SceneTables,
    ) -> Result<rayflow_pipeline::gpu::GpuResourceSet, GpuError> {
        let base = scene.nodes.len() as u32;
        let mut set = scene.upload_with_words(ctx, &self.words_at(base))?;
        set.library
            .add("cache_walk", crate::lookups::walk_module(self.lookup));
        Ok(set)
    }
}

/// `source` of a kernel that looks up the cache, composed with the library whose
/// `cache_walk` walks `lookup`'s structure.
fn lookup_source(
    lookup: LookupKind,
    (label, source, _): (&str, &str, &str),
) -> Result<Composed, GpuError> {
    super::library_with_cache(lookup)
        .compose_source(&format!("<{label} kernel>"), source, &[])
        .map_err(GpuError::Other)
}

/// A kernel that looks up the cache, compiled for `lookup`'s structure, with the cache's
/// words at group 1 (`tables`).
fn lookup_pass(
    ctx: &std::sync::Arc<GpuContext>,
    lookup: LookupKind,
    kernel: (&str, &str, &str),
    tables: &wgpu::BindGroupLayout,
) -> Result<ComputePass, GpuError> {
    let composed = lookup_source(lookup, kernel)?;
    ComputePass::new(ctx.clone(), kernel.0, &composed, kernel.2, &[tables])
}

/// Compile `pass` again for `lookup`'s structure.
fn recompile_for(
    pass: &mut ComputePass,
    lookup: LookupKind,
    kernel: (&str, &str, &str),
) -> Result<(), GpuError> {
    pass.recompile(&lookup_source(lookup, kernel)?, kernel.2)
}

/// The query kernel's shader: label, source, entry point.
const QUERY_KERNEL: (&str, &str, &str) = ("cache query", QUERY_WGSL, "cache_query_main");
/// The miss kernel's shader: label, source, entry point.
const MISS_KERNEL: (&str, &str, &str) = ("cache misses", MISS_WGSL, "cache_miss_main");

/// The bind group layout of a kernel's group 1 outside a render: the cache's words at
/// binding 2, as the render's scene group holds them.
fn tables_layout(ctx: &GpuContext) -> wgpu::BindGroupLayout {
    ctx.device
        .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cache tables"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: CACHE_WORDS_BINDING,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: true },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        })
}

/// `tables` uploaded as a group of [`tables_layout`] (the words start at word 0).
fn tables_group(
    ctx: &GpuContext,
    layout: &wgpu::BindGroupLayout,
    tables: &CacheTables,
) -> Result<wgpu::BindGroup, GpuError> {
    let words = ctx.buffer_init(
        "cache words",
        bytemuck::cast_slice(&tables.words_at(0)),
        wgpu::BufferUsages::STORAGE,
    )?;
    Ok(words_group(ctx, layout, &words, None))
}

/// A group of [`tables_layout`] over `words`: `size` bytes of it from the start, or all of it.
/// The binding's length matters: cache_lookup.wgsl finds the parameters at its end.
fn words_group(
    ctx: &GpuContext,
    layout: &wgpu::BindGroupLayout,
    words: &wgpu::Buffer,
    size: Option<std::num::NonZeroU64>,
) -> wgpu::BindGroup {
    ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("cache tables"),
        layout,
        entries: &[wgpu::BindGroupEntry {
            binding: CACHE_WORDS_BINDING,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: words,
                offset: 0,
                size,
            }),
        }],
    })
}

/// Batch queries outside the render graph: (position, normal) in, (irradiance, record
/// count) out — what the GPU tests compare with the CPU and the lookup-cost measurement
/// times. Group 0: queries, results; group 1: the cache's words at binding 2, as in a render.
const QUERY_WGSL: &str = include_str!("../cache_query.wgsl");

/// One lookup's result on the GPU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpuLookup {
    pub irradiance: [f32; 3],
    /// Records that contributed; 0 = a miss.
    pub records: u32,
}

/// The cache uploaded with the batch-query pipeline.
pub struct CacheQueryKernel {
    ctx: std::sync::Arc<GpuContext>,
    /// The structure the pass walks.
    lookup: LookupKind,
    pass: ComputePass,
    cache_layout: Option<wgpu::BindGroupLayout>,
    cache_group: wgpu::BindGroup,
    pub table_bytes: u64,
}

/// Queries uploaded for [`CacheQueryKernel::run`], with their result buffer.
pub struct QueryBatch {
    n: usize,
    group: wgpu::BindGroup,
    results: wgpu::Buffer,
    _buffers: [wgpu::Buffer; 2],
}

/// What a timed batch did.
#[derive(Clone, Debug)]
pub struct QueryTiming {
    pub results: Vec<GpuLookup>,
    /// Best wall time of one dispatch over all queries (submit to completion), seconds.
    pub best_seconds: f64,
}

impl CacheQueryKernel {
    pub fn new(
        ctx: std::sync::Arc<GpuContext>,
        tables: &CacheTables,
    ) -> Result<CacheQueryKernel, GpuError> {
        let cache_layout = tables_layout(&ctx);
        let cache_group = tables_group(&ctx, &cache_layout, tables)?;
        let mut k = Self::on_group(
            ctx,
            tables.lookup,
            &cache_layout,
            cache_group,
            tables.bytes(),
        )?;
        k.cache_layout = Some(cache_layout);
        Ok(k)
    }

    /// Replace the cache this kernel looks up in (a kernel made by [`Self::new`]; the
    /// pipeline is kept while the structure stays the same, so a cache build can query
    /// every pass's cache without compiling).
    pub fn set_tables(&mut self, tables: &CacheTables) -> Result<(), GpuError> {
        let layout = self.cache_layout.as_ref().ok_or_else(|| {
            GpuError::Other("set_tables needs a query kernel made by CacheQueryKernel::new".into())
        })?;
        if tables.lookup != self.lookup {
            recompile_for(&mut self.pass, tables.lookup, QUERY_KERNEL)?;
            self.lookup = tables.lookup;
        }
        self.cache_group = tables_group(&self.ctx, layout, tables)?;
        self.table_bytes = tables.bytes();
        Ok(())
    }

    /// The query kernel, compiled for `lookup`'s structure, with group 1 = `group` (of
    /// `layout`), which must hold such a cache at binding 2 (e.g. the render's scene group
    /// from [`CacheTables::upload_with_scene`], of a scene whose tables fit one binding
    /// each: the kernel reads them as the default library's `scene_tables` declares them).
    pub fn on_group(
        ctx: std::sync::Arc<GpuContext>,
        lookup: LookupKind,
        layout: &wgpu::BindGroupLayout,
        cache_group: wgpu::BindGroup,
        table_bytes: u64,
    ) -> Result<CacheQueryKernel, GpuError> {
        let pass = lookup_pass(&ctx, lookup, QUERY_KERNEL, layout)?;
        Ok(CacheQueryKernel {
            table_bytes,
            lookup,
            ctx,
            pass,
            cache_layout: None,
            cache_group,
        })
    }

    /// Look up every (position, normal) pair.
    pub fn lookup(&self, queries: &[([f32; 3], [f32; 3])]) -> Result<Vec<GpuLookup>, GpuError> {
        Ok(self.lookup_timed(queries, 0)?.results)
    }

    /// Upload `queries` once, to be looked up with [`Self::run`] against whatever tables the
    /// kernel holds then (a cache build queries the same G-buffer every pass).
    pub fn prepare(&self, queries: &[([f32; 3], [f32; 3])]) -> Result<QueryBatch, GpuError> {
        use wgpu::BufferUsages as U;
        let ctx = &self.ctx;
        let n = queries.len();
        let mut words: Vec<[f32; 4]> = Vec::with_capacity(2 * n.max(1));
        for (p, nrm) in queries {
            words.push([p[0], p[1], p[2], 0.0]);
            words.push([nrm[0], nrm[1], nrm[2], 0.0]);
        }
        if words.is_empty() {
            words.push([0.0; 4]);
        }
        let qbuf = ctx.buffer_init("cache queries", bytemuck::cast_slice(&words), U::STORAGE)?;
        let out_bytes = (n.max(1) * 16) as u64;
        let rbuf = ctx.buffer("cache results", out_bytes, U::STORAGE | U::COPY_SRC)?;
        let count = [n as u32, 0, 0, 0];
        let cbuf = ctx.buffer_init("query count", bytemuck::cast_slice(&count), U::UNIFORM)?;
        let group = self.pass.bind(&[
            ("cache_queries_in", &qbuf),
            ("cache_results", &rbuf),
            ("query_count", &cbuf),
        ])?;
        Ok(QueryBatch {
            n,
            group,
            results: rbuf,
            _buffers: [qbuf, cbuf],
        })
    }

    /// Look up a prepared batch in the current tables, `1 + repeats` dispatches (each timed),
    /// then read the results back.
    pub fn run(&self, batch: &QueryBatch, repeats: u32) -> Result<QueryTiming, GpuError> {
        let ctx = &self.ctx;
        let n = batch.n;
        let groups = self.pass.workgroups(n as u32);
        let mut best = f64::INFINITY;
        for _ in 0..=repeats {
            let mut enc = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("cache queries"),
                });
            self.pass
                .encode(&mut enc, &[&batch.group, &self.cache_group], groups);
            let t0 = std::time::Instant::now();
            ctx.queue.submit([enc.finish()]);
            ctx.wait()?;
            best = best.min(t0.elapsed().as_secs_f64());
        }
        ctx.check()?;
        let bytes = ctx.read_buffer(&batch.results, 0, (n * 16) as u64)?;
        let raw: &[[f32; 4]] = bytemuck::cast_slice(&bytes);
        let results = raw
            .iter()
            .map(|r| GpuLookup {
                irradiance: [r[0], r[1], r[2]],
                records: r[3].to_bits(),
            })
            .collect();
        Ok(QueryTiming {
            results,
            best_seconds: best,
        })
    }

    /// Look up every pair once, then `repeats` more times, timing each dispatch.
    pub fn lookup_timed(
        &self,
        queries: &[([f32; 3], [f32; 3])],
        repeats: u32,
    ) -> Result<QueryTiming, GpuError> {
        self.run(&self.prepare(queries)?, repeats)
    }
}

/// The cache build's miss lookups, GPU-resident: every usable pixel of the G-buffer is
/// looked up straight from the G-buffer pass's slot columns (no queries made or uploaded on
/// the host) and a miss sets the pixel's bit, so one bit per pixel comes back instead of a
/// result per query. Group 0: the position and shading-normal arenas, the usable bits, the
/// miss bits, the parameters; group 1: the cache's words at binding 2, as in a render.
pub const MISS_WGSL: &str = include_str!("../cache_miss.wgsl");

/// `MissParams` of [`MISS_WGSL`].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMissParams {
    pub pixels: u32,
    /// First element of the position column in its vec4 arena.
    pub position_base: u32,
    /// First element of the shading-normal column in its vec4 arena.
    pub normal_base: u32,
    pub _p0: u32,
}

/// A G-buffer column where the miss kernel reads it: the vec4 arena and the column's first
/// element in it (`GpuExecutor::column_buffer`).
pub type ColumnRef<'a> = (&'a wgpu::Buffer, u64);

/// The G-buffer a [`CacheMissKernel`] looks up: its bind group and the miss bits.
struct MissFrame {
    pixels: usize,
    group: wgpu::BindGroup,
    bits: wgpu::Buffer,
    _buffers: [wgpu::Buffer; 2],
}

/// The miss lookups of a cache build on the GPU: [`Self::set_gbuffer`] once per G-buffer,
/// [`Self::set_tables`] and [`Self::misses`] every pass.
pub struct CacheMissKernel {
    ctx: std::sync::Arc<GpuContext>,
    /// The structure the pass walks.
    lookup: LookupKind,
    pass: ComputePass,
    cache_layout: wgpu::BindGroupLayout,
    cache_group: Option<wgpu::BindGroup>,
    /// The tables' words, kept from pass to pass and grown by doubling: on an H200 a new
    /// 3 MiB buffer every pass (allocation and a mapped upload) took 5–10 ms.
    words: Option<wgpu::Buffer>,
    frame: Option<MissFrame>,
}

impl CacheMissKernel {
    /// Compile the kernel for `lookup`'s structure (at set-up, not in a build's time).
    pub fn new(
        ctx: std::sync::Arc<GpuContext>,
        lookup: LookupKind,
    ) -> Result<CacheMissKernel, GpuError> {
        let cache_layout = tables_layout(&ctx);
        let pass = lookup_pass(&ctx, lookup, MISS_KERNEL, &cache_layout)?;
        Ok(CacheMissKernel {
            ctx,
            lookup,
            pass,
            cache_layout,
            cache_group: None,
            words: None,
            frame: None,
        })
    }

    /// Look up this G-buffer of `pixels` pixels from now on: `position` and `normal` are
    /// its columns on the GPU (vec4 arenas; xyz are read), `usable` one bit per pixel
    /// where a lookup is made (`GBufferIo::usable_bits`).
    pub fn set_gbuffer(
        &mut self,
        position: ColumnRef<'_>,
        normal: ColumnRef<'_>,
        usable: &wgpu::Buffer,
        pixels: usize,
    ) -> Result<(), GpuError> {
        use wgpu::BufferUsages as U;
        let ctx = &self.ctx;
        let words = pixels.div_ceil(32).max(1);
        if usable.size() < (words * 4) as u64 {
            return Err(GpuError::Other(format!(
                "{} bytes of usable bits for {pixels} pixels",
                usable.size()
            )));
        }
        let base = |c: ColumnRef<'_>, what: &str| {
            u32::try_from(c.1).map_err(|_| {
                GpuError::Other(format!("the G-buffer {what} column starts past 2^32 words"))
            })
        };
        let params = GpuMissParams {
            pixels: u32::try_from(pixels)
                .map_err(|_| GpuError::Other(format!("{pixels} G-buffer pixels")))?,
            position_base: base(position, "position")?,
            normal_base: base(normal, "shading-normal")?,
            _p0: 0,
        };
        let miss_bits = ctx.buffer(
            "cache miss bits",
            (words * 4) as u64,
            U::STORAGE | U::COPY_SRC | U::COPY_DST,
        )?;
        let pbuf = ctx.buffer_init("cache miss params", bytemuck::bytes_of(&params), U::UNIFORM)?;
        let group = self.pass.bind(&[
            ("miss_positions", position.0),
            ("miss_normals", normal.0),
            ("miss_usable", usable),
            ("miss_bits", &miss_bits),
            ("miss_params", &pbuf),
        ])?;
        self.frame = Some(MissFrame {
            pixels,
            group,
            bits: miss_bits,
            _buffers: [usable.clone(), pbuf],
        });
        Ok(())
    }

    /// Look up in `tables` from now on.
    ///
    /// The words go into one buffer that lives across passes (written with
    /// `queue.write_buffer`, replaced by one twice as large when they outgrow it); the bind
    /// group binds exactly their length, because cache_lookup.wgsl finds the parameters
    /// at the end from `arrayLength`.
    pub fn set_tables(&mut self, tables: &CacheTables) -> Result<(), GpuError> {
        if tables.lookup != self.lookup {
            // Another structure than the one compiled for (at set-up): compile its walk.
            recompile_for(&mut self.pass, tables.lookup, MISS_KERNEL)?;
            self.lookup = tables.lookup;
        }
        let bytes = tables.bytes();
        let fits = self.words.as_ref().is_some_and(|b| b.size() >= bytes);
        if !fits {
            // Doubling, but never past the binding limit where the words themselves fit.
            let limit = self.ctx.limits.max_storage_buffer_binding_size;
            let capacity = bytes.next_power_of_two().max(1 << 16).min(limit.max(bytes));
            self.words = Some(self.ctx.buffer(
                "cache words",
                capacity,
                wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            )?);
        }
        let buffer = self.words.as_ref().expect("allocated above");
        // The layout of `words_at(0)`, written part by part rather than concatenated first.
        let records: &[u8] = bytemuck::cast_slice(&tables.records);
        let index: &[u8] = bytemuck::cast_slice(&tables.index);
        let params = tables.params_at(0);
        let queue = &self.ctx.queue;
        queue.write_buffer(buffer, 0, records);
        queue.write_buffer(buffer, records.len() as u64, index);
        queue.write_buffer(
            buffer,
            (records.len() + index.len()) as u64,
            bytemuck::bytes_of(&params),
        );
        self.cache_group = Some(words_group(
            &self.ctx,
            &self.cache_layout,
            buffer,
            std::num::NonZeroU64::new(bytes),
        ));
        Ok(())
    }

    /// The usable pixels of the G-buffer where the tables hold no valid record, ascending
    /// (after everything submitted so far, e.g. the G-buffer pass).
    pub fn misses(&self) -> Result<Vec<u32>, GpuError> {
        let (Some(frame), Some(cache_group)) = (&self.frame, &self.cache_group) else {
            return Err(GpuError::Other(
                "cache miss lookups need set_gbuffer and set_tables first".into(),
            ));
        };
        let ctx = &self.ctx;
        let groups = self.pass.workgroups(frame.pixels as u32);
        let mut enc = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("cache misses"),
            });
        enc.clear_buffer(&frame.bits, 0, None);
        self.pass
            .encode(&mut enc, &[&frame.group, cache_group], groups);
        ctx.queue.submit([enc.finish()]);
        let bytes = ctx.read_buffer(&frame.bits, 0, frame.bits.size())?;
        Ok(super::gbuffer_io::set_bits(bytemuck::cast_slice(&bytes)))
    }
}
