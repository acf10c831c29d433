//! The GPU context: adapter selection, device with the adapter's limits, error capture.
//!
//! * [`AdapterPolicy::Any`] (`backend = "gpu"`) takes any Vulkan adapter, lavapipe included,
//!   preferring a discrete GPU, then integrated, virtual, and CPU ones last.
//! * [`AdapterPolicy::RealGpu`] (`backend = "auto"`) takes only a real GPU (discrete,
//!   integrated or virtual); [`GpuContext::new`] returns `Ok(None)` when there is none, so the
//!   caller runs on the CPU.
//!
//! [`ContextOptions::adapter`] picks the adapter whose name contains it (for `RealGpu` too:
//! an adapter named on purpose is taken even when it is a software one).
//!
//! The device is requested with the adapter's own limits (storage buffers per stage, binding
//! and buffer sizes) and with the timestamp features where the adapter has them.
//! [`ContextOptions::max_binding`] and [`ContextOptions::max_buffer`] request lower
//! `max_storage_buffer_binding_size` / `max_buffer_size` (to see how a render meets a small
//! GPU's limits on a big one; the tests use them). wgpu's
//! validation errors and device loss are captured (not panics) and surface as [`GpuError`]
//! from [`GpuContext::check`] and [`GpuContext::wait`].
//!
//! A process that runs many pieces of work one after another (a benchmark) can share one
//! context among them ([`share_context`], [`GpuContext::any_shared`]): on an H200 a bench
//! that opened a fresh Vulkan instance and device per run found no adapter at all after 29
//! runs.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use super::error::GpuError;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterPolicy {
    /// Any Vulkan adapter, software rasterisers (lavapipe) included.
    Any,
    /// Only a hardware (or virtualised hardware) GPU.
    RealGpu,
}

/// How a context is opened: which adapter, and device limits below the adapter's.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ContextOptions {
    /// Take the adapter whose name contains this (case-insensitive). With
    /// [`AdapterPolicy::RealGpu`] an adapter named on purpose is taken even when it is a
    /// software one.
    pub adapter: Option<String>,
    /// Request the device with `max_storage_buffer_binding_size` at most this many bytes.
    pub max_binding: Option<u64>,
    /// Request the device with `max_buffer_size` at most this many bytes (the binding size
    /// is lowered with it).
    pub max_buffer: Option<u64>,
    /// [`GpuContext::open_many`]: when more devices are asked for than there are adapters,
    /// open the rest as logical devices on the first adapter (a render over several devices
    /// tested on one GPU or on lavapipe) instead of failing.
    pub logical_devices: bool,
}

pub struct GpuContext {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub features: wgpu::Features,
    /// The adapter's largest device-local memory heap, where Vulkan reports it
    /// ([`device_local_memory`]).
    pub device_memory: Option<u64>,
    /// The largest piece of a buffer [`buffer_with`](Self::buffer_with) fills at once
    /// ([`FILL_CHUNK`]; a test lowers it to fill through many chunks).
    pub fill_chunk: u64,
    errors: Arc<Mutex<Vec<String>>>,
    lost: Arc<Mutex<Option<String>>>,
    /// The readback staging buffer, kept and grown: a fresh mappable buffer per readback
    /// cost a host allocation and its zeroing (tens of ms for a 1024×768 G-buffer).
    staging: Mutex<Option<wgpu::Buffer>>,
    /// The clock warm-up's kernel, made on first use (clock_warmup.rs).
    pub(super) clock_warmup: std::sync::OnceLock<super::clock_warmup::ClockWarmupKernel>,
    /// The options the device was opened with (a logical device opens with the same).
    options: ContextOptions,
}

/// The largest piece of a buffer [`GpuContext::buffer_with`] fills at once (64 MiB).
pub const FILL_CHUNK: u64 = 64 << 20;

/// What an adapter offers a device ([`GpuContext::probe_adapter`]).
#[derive(Clone, Debug)]
pub struct AdapterOffer {
    pub info: wgpu::AdapterInfo,
    /// The limits a device would be requested with (lowered where the options ask).
    pub limits: wgpu::Limits,
    pub device_memory: Option<u64>,
}

/// The adapter for the policy (and `options.adapter`), with its instance. `Ok(None)`: none
/// matches `RealGpu`; for `Any`, a missing adapter is an error naming what was seen.
fn pick_adapter(
    policy: AdapterPolicy,
    options: &ContextOptions,
) -> Result<Option<(wgpu::Instance, wgpu::Adapter)>, GpuError> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::VULKAN;
    let instance = wgpu::Instance::new(desc);
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
    let seen: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
    let wanted = options.adapter.clone().filter(|s| !s.is_empty());
    let mut candidates: Vec<wgpu::Adapter> = adapters
        .into_iter()
        .filter(|a| {
            let info = a.get_info();
            (policy == AdapterPolicy::Any || is_real_gpu(info.device_type) || wanted.is_some())
                && wanted
                    .as_ref()
                    .map(|w| info.name.to_lowercase().contains(&w.to_lowercase()))
                    .unwrap_or(true)
        })
        .collect();
    candidates.sort_by_key(|a| type_rank(a.get_info().device_type));
    let Some(adapter) = candidates.into_iter().next() else {
        if policy == AdapterPolicy::RealGpu {
            return Ok(None);
        }
        let filter = wanted
            .map(|w| format!(" whose name contains '{w}'"))
            .unwrap_or_default();
        return Err(GpuError::NoAdapter(format!(
            "no Vulkan adapter{filter}; adapters seen: {}. Install a Vulkan driver (for a CPU fallback: apt-get install mesa-vulkan-drivers, which provides lavapipe)",
            if seen.is_empty() { "none".to_string() } else { seen.join(", ") }
        )));
    };
    Ok(Some((instance, adapter)))
}

/// The size of the adapter's largest device-local memory heap, from Vulkan's memory
/// properties (wgpu does not report it); None where the adapter is not a Vulkan one.
pub fn device_local_memory(adapter: &wgpu::Adapter) -> Option<u64> {
    // SAFETY: the hal adapter is only read (its physical device's memory properties), while
    // the wgpu adapter it belongs to is alive.
    let hal = unsafe { adapter.as_hal::<wgpu::hal::api::Vulkan>() }?;
    let props = unsafe {
        hal.shared_instance()
            .raw_instance()
            .get_physical_device_memory_properties(hal.raw_physical_device())
    };
    // VK_MEMORY_HEAP_DEVICE_LOCAL_BIT
    props
        .memory_heaps_as_slice()
        .iter()
        .filter(|h| h.flags.as_raw() & 1 != 0)
        .map(|h| h.size)
        .max()
}

fn type_rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

fn is_real_gpu(t: wgpu::DeviceType) -> bool {
    matches!(
        t,
        wgpu::DeviceType::DiscreteGpu
            | wgpu::DeviceType::IntegratedGpu
            | wgpu::DeviceType::VirtualGpu
    )
}

/// One line per adapter: "name (type, backend)".
fn describe(a: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", a.name, a.device_type, a.backend)
}

/// The process's shared context, once [`share_context`] asked for one and it was opened.
static SHARED: Mutex<Option<Arc<GpuContext>>> = Mutex::new(None);
static SHARING: AtomicBool = AtomicBool::new(false);

/// From now on [`GpuContext::any_shared`] hands out one shared context (each piece of work
/// still has its own buffers and pipelines); until then each call opens a fresh one.
pub fn share_context() {
    SHARING.store(true, Ordering::Relaxed);
}

/// Between two pieces of work on the shared context: wait for its queue, then, with
/// `probe`, one tiny real submission, waited for ([`GpuContext::probe_latency`]), which lets
/// wgpu free the finished work's buffers now rather than during the next one's batches.
/// Returns the probe's seconds; a no-op without a shared context. In one bench process (an
/// H200), a 0.08-s render after a cache build took 3 samples per pixel without the probe
/// and 26 with it (0.4–0.9 ms each).
pub fn settle_shared_context(probe: bool) -> Result<f64, GpuError> {
    let ctx = SHARED.lock().ok().and_then(|g| g.clone());
    match (ctx, probe) {
        (None, _) => Ok(0.0),
        (Some(ctx), false) => ctx.wait().map(|()| 0.0),
        // The probe waits for everything submitted before it too.
        (Some(ctx), true) => ctx.probe_latency(),
    }
}

impl GpuContext {
    /// A context on any adapter ([`AdapterPolicy::Any`], `options`): once [`share_context`]
    /// was called, the process's shared one (opened at the first such call).
    pub fn any_shared(options: &ContextOptions) -> Result<Option<Arc<GpuContext>>, GpuError> {
        let sharing = SHARING.load(Ordering::Relaxed);
        if let (true, Some(c)) = (sharing, SHARED.lock().ok().and_then(|g| g.clone())) {
            return Ok(Some(c));
        }
        let ctx = Self::with_options(AdapterPolicy::Any, options)?.map(Arc::new);
        if let (true, Ok(mut g)) = (sharing, SHARED.lock()) {
            g.clone_from(&ctx);
        }
        Ok(ctx)
    }

    /// Find an adapter for the policy and open a device on it with the default
    /// [`ContextOptions`] (see [`with_options`](Self::with_options)).
    pub fn new(policy: AdapterPolicy) -> Result<Option<GpuContext>, GpuError> {
        Self::with_options(policy, &ContextOptions::default())
    }

    /// Find an adapter for the policy (and `options.adapter`) and open a device on it.
    /// `Ok(None)`: no adapter matches `RealGpu` (run on the CPU instead). For `Any`, a
    /// missing adapter is an error.
    pub fn with_options(
        policy: AdapterPolicy,
        options: &ContextOptions,
    ) -> Result<Option<GpuContext>, GpuError> {
        match pick_adapter(policy, options)? {
            Some((instance, adapter)) => Self::open(instance, adapter, options).map(Some),
            None => Ok(None),
        }
    }

    /// What a device [`with_options`](Self::with_options) would open offers, without
    /// opening one: the adapter, the limits it would be requested with, its device-local
    /// memory. For a check before anything is built (a scene's size against the limits).
    pub fn probe_adapter(
        policy: AdapterPolicy,
        options: &ContextOptions,
    ) -> Result<Option<AdapterOffer>, GpuError> {
        Ok(
            pick_adapter(policy, options)?.map(|(_, adapter)| AdapterOffer {
                info: adapter.get_info(),
                limits: lowered_limits(adapter.limits(), options),
                device_memory: device_local_memory(&adapter),
            }),
        )
    }

    /// Another device on this context's adapter (a second `request_device`): a logical
    /// device with its own queue and memory, how a render over several devices is tested
    /// on one adapter (lavapipe).
    pub fn open_logical(&self) -> Result<GpuContext, GpuError> {
        Self::open(self.instance.clone(), self.adapter.clone(), &self.options)
    }

    /// The options this context was opened with.
    pub fn options(&self) -> &ContextOptions {
        &self.options
    }

    /// Devices for a render over several GPUs (`--gpus`): one per hardware adapter (or
    /// any Vulkan adapter for `AdapterPolicy::Any` when there is no hardware one), at most
    /// `n` of them (None: all). Asking for more than there are is an error naming what was
    /// found, unless `options.logical_devices`, which opens the rest as logical devices on
    /// the first adapter (for tests). Every device gets `options`' limits.
    pub fn open_many(
        policy: AdapterPolicy,
        n: Option<usize>,
        options: &ContextOptions,
    ) -> Result<Vec<GpuContext>, GpuError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        adapters.sort_by_key(|a| type_rank(a.get_info().device_type));
        let seen: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
        let real: Vec<wgpu::Adapter> = adapters
            .iter()
            .filter(|a| is_real_gpu(a.get_info().device_type))
            .cloned()
            .collect();
        let usable = if !real.is_empty() || policy == AdapterPolicy::RealGpu {
            real
        } else {
            adapters.into_iter().take(1).collect()
        };
        let Some(first) = usable.first().cloned() else {
            return Err(GpuError::NoAdapter(format!(
                "no adapter for a render over several GPUs; adapters seen: {}",
                if seen.is_empty() {
                    "none".to_string()
                } else {
                    seen.join(", ")
                }
            )));
        };
        let want = n.unwrap_or(usable.len()).max(1);
        if want > usable.len() && !options.logical_devices {
            return Err(GpuError::NoAdapter(format!(
                "{want} GPUs asked for, {} found ({}); with logical devices allowed the rest open as logical devices on the first",
                usable.len(),
                seen.join(", ")
            )));
        }
        let mut out = Vec::new();
        for k in 0..want {
            let a = usable.get(k).cloned().unwrap_or_else(|| first.clone());
            out.push(Self::open(instance.clone(), a, options)?);
        }
        Ok(out)
    }

    /// Open a device on `adapter` with its full limits (lowered where `options` asks), the
    /// timestamp features it has and SPIR-V passthrough where it has it.
    pub fn open(
        instance: wgpu::Instance,
        adapter: wgpu::Adapter,
        options: &ContextOptions,
    ) -> Result<GpuContext, GpuError> {
        let info = adapter.get_info();
        let limits = lowered_limits(adapter.limits(), options);
        let wanted = wgpu::Features::TIMESTAMP_QUERY
            | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS
            | wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES;
        let mut features = adapter.features() & wanted;
        if !features.contains(wgpu::Features::TIMESTAMP_QUERY) {
            features = wgpu::Features::empty();
        }
        // SPIR-V as naga writes it, for the kernels that leave a variable uninitialised
        // (spirv.rs).
        features |= adapter.features() & wgpu::Features::PASSTHROUGH_SHADERS;
        let desc = wgpu::DeviceDescriptor {
            label: Some("rayflow"),
            required_features: features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) =
            pollster::block_on(adapter.request_device(&desc)).map_err(|e| GpuError::Device {
                adapter: describe(&info),
                msg: e.to_string(),
            })?;
        let errors: Arc<Mutex<Vec<String>>> = Arc::default();
        let lost: Arc<Mutex<Option<String>>> = Arc::default();
        {
            let errors = errors.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                if let Ok(mut v) = errors.lock() {
                    v.push(e.to_string());
                }
            }));
            let lost = lost.clone();
            device.set_device_lost_callback(move |reason, msg| {
                if let Ok(mut l) = lost.lock() {
                    *l = Some(format!("{reason:?}: {msg}"));
                }
            });
        }
        let features = device.features();
        let limits = device.limits();
        let device_memory = device_local_memory(&adapter);
        Ok(GpuContext {
            instance,
            adapter,
            device,
            queue,
            info,
            limits,
            features,
            device_memory,
            fill_chunk: FILL_CHUNK,
            errors,
            lost,
            staging: Mutex::new(None),
            clock_warmup: std::sync::OnceLock::new(),
            options: options.clone(),
        })
    }

    /// "name (type, backend)".
    pub fn describe(&self) -> String {
        describe(&self.info)
    }

    pub fn is_software(&self) -> bool {
        !is_real_gpu(self.info.device_type)
    }

    /// Timestamp queries at pass boundaries are available.
    pub fn has_timestamps(&self) -> bool {
        self.features.contains(wgpu::Features::TIMESTAMP_QUERY)
    }

    /// Why the device was lost, if it was (a failure after that is its consequence).
    pub fn lost(&self) -> Option<String> {
        self.lost.lock().ok().and_then(|l| l.clone())
    }

    /// Errors captured since the last check, or device loss.
    pub fn check(&self) -> Result<(), GpuError> {
        if let Some(l) = self.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(GpuError::DeviceLost(l));
        }
        let errs: Vec<String> = self
            .errors
            .lock()
            .map(|mut v| std::mem::take(&mut *v))
            .unwrap_or_default();
        if !errs.is_empty() {
            return Err(GpuError::Wgpu(errs.join("; ")));
        }
        Ok(())
    }

    /// Carry out the `queue.write_buffer` calls made so far and wait for them: wgpu only
    /// stages those writes, and copies them at the next submission, which would otherwise be
    /// a timed batch's (a render's whole-pass work items are 69 MB at 1024×768). The
    /// submission is a real one (the latency probe), which also lets wgpu free the buffers
    /// dropped since the last one (see [`probe_latency`](Self::probe_latency)).
    pub fn flush_writes(&self) -> Result<(), GpuError> {
        self.probe_latency().map(|_| ())
    }

    /// Seconds one tiny submission (a 256-byte clear) takes to come back: the queue's
    /// latency when it is idle (tens of microseconds on a hardware GPU).
    ///
    /// A submission that completes is also when wgpu frees the buffers dropped before it.
    /// Without one, the gigabytes of a finished render (or of a cache build's passes) were
    /// freed while the next render's batches polled: on an H200 and an H100 each of its
    /// read-backs then took about 15 ms longer for a few hundred milliseconds, and `path`
    /// rendered 3 spp in 0.08 s where it renders 26.
    pub fn probe_latency(&self) -> Result<f64, GpuError> {
        let probe = self.buffer("latency probe", 256, wgpu::BufferUsages::COPY_DST)?;
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("latency probe"),
            });
        enc.clear_buffer(&probe, 0, None);
        let t = std::time::Instant::now();
        self.queue.submit([enc.finish()]);
        self.wait()?;
        Ok(t.elapsed().as_secs_f64())
    }

    /// Block until the queue is idle, then [`check`](Self::check).
    pub fn wait(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::DeviceLost(format!("while waiting for the GPU: {e}")))?;
        self.check()
    }

    /// A storage buffer of `size` bytes fits the adapter's limits (binding and buffer size).
    pub fn check_storage_size(&self, name: &str, size: u64) -> Result<(), GpuError> {
        let binding = self.limits.max_storage_buffer_binding_size;
        if size > binding {
            return Err(GpuError::TooLarge {
                name: name.to_string(),
                size,
                limit: "max_storage_buffer_binding_size",
                max: binding,
            });
        }
        self.check_buffer_size(name, size)
    }

    pub fn check_buffer_size(&self, name: &str, size: u64) -> Result<(), GpuError> {
        if size > self.limits.max_buffer_size {
            return Err(GpuError::TooLarge {
                name: name.to_string(),
                size,
                limit: "max_buffer_size",
                max: self.limits.max_buffer_size,
            });
        }
        Ok(())
    }

    pub fn check_uniform_size(&self, name: &str, size: u64) -> Result<(), GpuError> {
        let max = self.limits.max_uniform_buffer_binding_size;
        if size > max {
            return Err(GpuError::TooLarge {
                name: name.to_string(),
                size,
                limit: "max_uniform_buffer_binding_size",
                max,
            });
        }
        Ok(())
    }

    /// A buffer for `contents` (padded to 16 bytes and at least 16), after the size checks.
    pub fn buffer_init(
        &self,
        name: &str,
        contents: &[u8],
        usage: wgpu::BufferUsages,
    ) -> Result<wgpu::Buffer, GpuError> {
        self.buffer_with(name, contents.len() as u64, usage, |at, mut view| {
            let at = at as usize;
            let n = view.len().min(contents.len() - at);
            view.slice(..n).copy_from_slice(&contents[at..at + n])
        })
    }

    /// A buffer of `size` bytes (padded to 16 and at least 16), after the size checks, whose
    /// contents `fill(offset, dst)` writes straight into write-only memory (zeroed before)
    /// from byte `offset` of the buffer, so the host makes no copy of them. Up to
    /// [`fill_chunk`](Self::fill_chunk) bytes are one mapping of the buffer (`fill` called
    /// once); a larger
    /// buffer is filled a chunk at a time through staging buffers of that size, each
    /// carried out before the next, so the host holds one chunk of it at a time beside the
    /// caller's own data (wgpu's staging copy of a 2 GiB binding mapped whole was 2 GiB).
    pub fn buffer_with(
        &self,
        name: &str,
        size: u64,
        usage: wgpu::BufferUsages,
        mut fill: impl FnMut(u64, wgpu::WriteOnly<'_, [u8]>),
    ) -> Result<wgpu::Buffer, GpuError> {
        let data = size;
        let size = size.max(16).next_multiple_of(16);
        if usage.contains(wgpu::BufferUsages::STORAGE) {
            self.check_storage_size(name, size)?;
        } else if usage.contains(wgpu::BufferUsages::UNIFORM) {
            self.check_uniform_size(name, size)?;
        }
        self.check_buffer_size(name, size)?;
        let chunk = self.fill_chunk.max(4) & !3;
        let chunked = size > chunk;
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(name),
            size,
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: !chunked,
        });
        if !chunked {
            {
                let mut view = buf
                    .get_mapped_range_mut(..)
                    .map_err(|e| GpuError::Wgpu(format!("mapping '{name}': {e}")))?;
                fill(0, view.slice(..));
            }
            buf.unmap();
            return Ok(buf);
        }
        let mut at = 0;
        while at < data {
            let n = chunk.min(data - at).next_multiple_of(4);
            let len = wgpu::BufferSize::new(n).expect("a chunk of bytes");
            let mut view = self.queue.write_buffer_with(&buf, at, len).ok_or_else(|| {
                GpuError::Wgpu(format!(
                    "writing '{name}' at byte {at}: {}",
                    self.check()
                        .err()
                        .map(|e| e.to_string())
                        .unwrap_or_default()
                ))
            })?;
            fill(at, view.slice(..));
            drop(view);
            self.flush_writes()?;
            at += n;
        }
        Ok(buf)
    }

    /// A zeroed buffer of `size` bytes, after the size checks.
    pub fn buffer(
        &self,
        name: &str,
        size: u64,
        usage: wgpu::BufferUsages,
    ) -> Result<wgpu::Buffer, GpuError> {
        let size = size.max(16).next_multiple_of(16);
        if usage.contains(wgpu::BufferUsages::STORAGE) {
            self.check_storage_size(name, size)?;
        } else if usage.contains(wgpu::BufferUsages::UNIFORM) {
            self.check_uniform_size(name, size)?;
        }
        self.check_buffer_size(name, size)?;
        Ok(self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(name),
            size,
            usage,
            mapped_at_creation: false,
        }))
    }

    /// Read `len` bytes of `buffer` from `offset` (the buffer needs COPY_SRC); waits.
    pub fn read_buffer(
        &self,
        buffer: &wgpu::Buffer,
        offset: u64,
        len: u64,
    ) -> Result<Vec<u8>, GpuError> {
        Ok(self
            .read_buffers(&[(buffer, offset, len)])?
            .pop()
            .expect("one range read"))
    }

    /// Read several `(buffer, offset, len)` ranges with one staging buffer, one submit and
    /// one map: a readback costs a round trip to the GPU, so the columns a pass returns
    /// together are fetched together. Waits.
    pub fn read_buffers(
        &self,
        ranges: &[(&wgpu::Buffer, u64, u64)],
    ) -> Result<Vec<Vec<u8>>, GpuError> {
        self.read_buffers_with(ranges, |views| views.iter().map(|v| v.to_vec()).collect())
    }

    /// Make sure the staging buffer holds `bytes` (so the first readback of a build does
    /// not pay for allocating it).
    pub fn reserve_readback(&self, bytes: u64) -> Result<(), GpuError> {
        self.staging_buffer(bytes).map(|_| ())
    }

    fn staging_buffer(&self, bytes: u64) -> Result<wgpu::Buffer, GpuError> {
        let mut slot = self.staging.lock().unwrap_or_else(|e| e.into_inner());
        match slot.as_ref() {
            Some(b) if b.size() >= bytes => Ok(b.clone()),
            _ => {
                let b = self.buffer(
                    "readback",
                    bytes.next_power_of_two().max(1 << 16),
                    wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                )?;
                *slot = Some(b.clone());
                Ok(b)
            }
        }
    }

    /// [`Self::read_buffers`] without the copies: `f` gets each range's bytes in the mapped
    /// staging buffer (4-byte aligned) and returns what it builds from them.
    pub fn read_buffers_with<R>(
        &self,
        ranges: &[(&wgpu::Buffer, u64, u64)],
        f: impl FnOnce(&[&[u8]]) -> R,
    ) -> Result<R, GpuError> {
        // Copies land at 4-byte aligned offsets of the staging buffer.
        let mut at = Vec::with_capacity(ranges.len());
        let mut total = 0u64;
        for &(_, _, len) in ranges {
            at.push(total);
            total += len.next_multiple_of(4).max(4);
        }
        let total = total.max(4);
        // One readback at a time owns the staging buffer (the lock spans copy and map).
        let staging = self.staging_buffer(total)?;
        let _guard = self.staging.lock().unwrap_or_else(|e| e.into_inner());
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("readback"),
            });
        for (&(buffer, offset, len), &dst) in ranges.iter().zip(&at) {
            let len4 = len.next_multiple_of(4).max(4);
            enc.copy_buffer_to_buffer(buffer, offset, &staging, dst, len4);
        }
        self.queue.submit([enc.finish()]);
        map_read_with(self, &staging, total, |all| {
            let views: Vec<&[u8]> = ranges
                .iter()
                .zip(&at)
                .map(|(&(_, _, len), &dst)| &all[dst as usize..(dst + len) as usize])
                .collect();
            f(&views)
        })
    }
}

/// The adapter's limits, with the binding and buffer sizes lowered where `options` asks for
/// less (never below 16 bytes).
fn lowered_limits(mut limits: wgpu::Limits, options: &ContextOptions) -> wgpu::Limits {
    if let Some(b) = options.max_binding {
        limits.max_storage_buffer_binding_size =
            limits.max_storage_buffer_binding_size.min(b.max(16));
    }
    if let Some(b) = options.max_buffer {
        limits.max_buffer_size = limits.max_buffer_size.min(b.max(16));
        limits.max_storage_buffer_binding_size = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
    }
    limits
}

/// Map a MAP_READ buffer's first `len` bytes and copy them out (waits for the GPU).
pub fn map_read(ctx: &GpuContext, staging: &wgpu::Buffer, len: u64) -> Result<Vec<u8>, GpuError> {
    map_read_with(ctx, staging, len, |bytes| bytes.to_vec())
}

/// Map `len` bytes of `staging` for reading, hand them to `f`, unmap. Waits for the GPU.
pub fn map_read_with<R>(
    ctx: &GpuContext,
    staging: &wgpu::Buffer,
    len: u64,
    f: impl FnOnce(&[u8]) -> R,
) -> Result<R, GpuError> {
    let (tx, rx) = std::sync::mpsc::channel();
    staging.map_async(wgpu::MapMode::Read, 0..len, move |r| {
        let _ = tx.send(r);
    });
    ctx.wait()?;
    match rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(GpuError::Wgpu(format!("mapping a readback buffer: {e}"))),
        Err(_) => {
            return Err(GpuError::Wgpu(
                "mapping a readback buffer: the callback never ran".into(),
            ))
        }
    }
    // Unmapped on every path: the staging buffer is kept, and a buffer left mapped would
    // fail every later readback.
    let out = match staging.get_mapped_range(0..len) {
        Ok(view) => Ok(f(&view)),
        Err(e) => Err(GpuError::Wgpu(format!("reading a mapped buffer: {e}"))),
    };
    staging.unmap();
    out
}
