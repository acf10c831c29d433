//! Errors of the GPU executor: every failure is a message, never a panic.

#[derive(thiserror::Error, Debug)]
pub enum GpuError {
    /// No adapter matched the request (the message says what was looked for and seen).
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    #[error("requesting a device from '{adapter}': {msg}")]
    Device { adapter: String, msg: String },
    #[error("the GPU device was lost: {0}")]
    DeviceLost(String),
    /// A buffer larger than an adapter limit.
    #[error("buffer '{name}' needs {size} bytes ({}), more than the adapter's {limit} of {max} bytes ({})", mib(*size), mib(*max))]
    TooLarge {
        name: String,
        size: u64,
        limit: &'static str,
        max: u64,
    },
    /// A scene whose tables cannot fit the device (the message names the table, what it
    /// needs and the adapter's limit).
    #[error("{0}")]
    SceneTooLarge(String),
    #[error("stage '{stage}' needs {needed} storage buffers, more than the adapter's max_storage_buffers_per_shader_stage = {max}")]
    TooManyBindings {
        stage: String,
        needed: u32,
        max: u32,
    },
    /// WGSL that does not compose, parse or validate; the message has the source location.
    #[error("shader for '{stage}': {msg}")]
    Shader { stage: String, msg: String },
    #[error("stage '{0}' has no GPU kernel")]
    NoKernel(String),
    #[error("slot: {0}")]
    Slot(String),
    /// A wgpu validation or out-of-memory error reported by the device.
    #[error("wgpu: {0}")]
    Wgpu(String),
    #[error("{0}")]
    Other(String),
}

impl GpuError {
    /// Whether this is work the device cannot take at all (over its limits), as opposed to
    /// work that failed on it.
    pub fn is_refusal(&self) -> bool {
        matches!(
            self,
            GpuError::TooLarge { .. }
                | GpuError::TooManyBindings { .. }
                | GpuError::SceneTooLarge(_)
        )
    }
}

fn mib(b: u64) -> String {
    format!("{:.1} MiB", b as f64 / (1024.0 * 1024.0))
}
