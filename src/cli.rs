//! Command-line interface definitions (clap).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};
use rayflow_kernels::config::{Accel, Backend, Integrator, Named};

/// "Shorthand for --set KEY=NAME (a, b, c)": a shorthand flag's help, from the key's names.
fn shorthand<T: Named>() -> String {
    format!("Shorthand for --set {}=NAME ({})", T::KEY, T::list())
}

#[derive(Parser, Debug)]
#[command(
    name = "rayflow",
    version,
    about = "Hybrid irradiance-cache + adaptive path tracing renderer, a staged SoA pipeline on GPUs and CPUs"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    #[command(flatten)]
    pub gpu: GpuArgs,
    /// Log filter, as RUST_LOG writes it: TARGET=LEVEL pairs or a bare level, comma-separated.
    /// Targets: rayflow::gpu::batches (debug: each GPU batch's wall time, each clock
    /// warm-up's submissions, the bench's settling between runs), rayflow::cache (debug:
    /// a line per cache pass, gather batch and miss lookup, where a build's time goes) and
    /// rayflow::memory (debug: the resident set and its peak after each step of a GPU
    /// render's set-up); `--log rayflow=debug` turns them all on. Lines go to stderr.
    #[arg(long, global = true, value_name = "FILTER")]
    pub log: Option<String>,
}

/// How GPU contexts are opened and the GPU executor runs, for every command that uses a GPU
/// (global flags: they may stand before or after the command).
#[derive(Args, Debug, Clone, Default)]
pub struct GpuArgs {
    /// Take the Vulkan adapter whose name contains TEXT (case-insensitive). With
    /// `--backend auto` an adapter named on purpose is taken even when it is a software one.
    #[arg(long, global = true, value_name = "TEXT")]
    pub gpu_adapter: Option<String>,
    /// Request the device with max_storage_buffer_binding_size lowered to BYTES (to see how
    /// a render meets a small GPU's limits on a big one: the scene's tables split into pages
    /// of at most BYTES).
    #[arg(long, global = true, value_name = "BYTES")]
    pub gpu_max_binding: Option<u64>,
    /// Request the device with max_buffer_size (and the binding size with it) lowered to
    /// BYTES.
    #[arg(long, global = true, value_name = "BYTES")]
    pub gpu_max_buffer: Option<u64>,
    /// With `--gpus N` and fewer than N adapters, open the rest as logical devices on the
    /// first adapter (a render over several devices tested on one GPU) instead of failing.
    #[arg(long, global = true)]
    pub gpu_logical_devices: bool,
    /// Create shader modules without runtime bounds checks.
    #[arg(long, global = true)]
    pub gpu_trusted_shaders: bool,
    /// Leave the walk's stack uninitialised (WGSL zero-fills it when each invocation
    /// starts): the render's kernels go to the driver as SPIR-V without that fill, which
    /// needs the adapter's SPIR-V passthrough.
    #[arg(long, global = true)]
    pub gpu_uninit_stack: bool,
    /// Bounces the first batch's loop dispatches between two reads of its queue length
    /// (later batches start with the bounces the last one needed) [default: 4].
    #[arg(long, global = true, value_name = "K",
          value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub gpu_bounces_per_sync: Option<u32>,
    /// Workgroups of a persistent dispatch (`traversal.distribution` persistent-static or
    /// persistent-atomic) [default: 2048].
    #[arg(long, global = true, value_name = "G",
          value_parser = clap::value_parser!(u32).range(1..))]
    pub gpu_persistent_groups: Option<u32>,
    /// Per-stage GPU timestamp queries where the adapter has them (a query between every
    /// two dispatches costs GPU time, so they are off unless asked for): per-stage times in
    /// the "gpu:" line, the sidecar and the bench's results.
    #[arg(long, global = true)]
    pub gpu_timestamps: bool,
    /// Leave the zero-filling of the slot buffers to wgpu, which does it at their first use
    /// (inside the first timed batch), instead of clearing them at set-up (for comparison).
    #[arg(long, global = true)]
    pub gpu_no_clear_slots: bool,
}

/// The GPU clock warm-up before timed GPU loops (`render`, `bench`).
#[derive(Args, Debug, Clone)]
pub struct WarmClocksArgs {
    /// When timed GPU loops first warm the GPU's clocks with a small kernel: `armed` (the
    /// bench, before each measured run), `always` (single renders too) or `never`.
    #[arg(long, value_enum, default_value_t = crate::setup::WarmClocksWhen::Armed)]
    pub warm_clocks: crate::setup::WarmClocksWhen,
    /// Shortest clock warm-up, seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.1, value_parser = parse_seconds)]
    pub warm_clocks_min: f64,
    /// Longest clock warm-up, seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0, value_parser = parse_seconds)]
    pub warm_clocks_max: f64,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene to PNG and/or EXR.
    Render(RenderArgs),
    /// Print the pruned stage graph for a scene and variant.
    Graph(GraphArgs),
    /// Compare two EXR images: RMSE, relMSE, SMAPE, FLIP, mean luminance, heatmap.
    Compare(CompareArgs),
    /// Join the parts of a render (`render --part K/N`) into its image.
    Merge(crate::parts::MergeArgs),
    /// Render or extend a reference image (unbiased path, CPU, resumable).
    Reference(ReferenceArgs),
    /// Run a benchmark suite: variants × budgets against references; CSV, JSON, plots, summary.
    Bench(BenchArgs),
    /// Accel studies: backends on identical rays (`study accel`), build scaling (`study build`).
    Study(crate::study::StudyArgs),
    /// Stress suite: generated scenes that try to break intersection, accels, offsets, film.
    Stress(crate::stress::StressArgs),
}

#[derive(Args, Debug)]
pub struct ReferenceArgs {
    /// A built-in name, a TOML scene file, a scene folder or an OBJ (as for `render`).
    pub scene: String,
    /// Samples per pixel to add.
    #[arg(long, conflicts_with = "time", required_unless_present = "time")]
    pub spp: Option<u32>,
    /// Seconds to render (whole passes; at least one).
    #[arg(long)]
    pub time: Option<f64>,
    /// Output EXR, a name ending in .exr (default SCENE_WxH_ref.exr); its .film (raw sums)
    /// and .json (sidecar) go next to it. If it exists with the same scene, camera, size and
    /// seed stream, samples are added to it.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Film size WxH (default: the scene's).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Seed of the sample stream (default: the reference stream, distinct from render seeds).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override a path-tracing key, e.g. --set path.max_depth=64 (integrator stays `path`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// The suite TOML (see benches/suites/).
    pub suite: PathBuf,
    /// Output folder: results.csv, results.json, summary.md, plots/, images/, references/.
    #[arg(long, required_unless_present = "dry_run")]
    pub out: Option<PathBuf>,
    /// Skip runs whose variant this build cannot run (reason in the summary) instead of
    /// failing before anything runs.
    #[arg(long)]
    pub skip_invalid: bool,
    /// Reference cache folder (default: the suite's reference_dir, else OUT/references).
    #[arg(long)]
    pub references: Option<PathBuf>,
    /// Run only these scenes of the suite (labels, comma-separated), e.g. to spread a long
    /// suite over several calls of a time-limited machine.
    #[arg(long, value_delimiter = ',')]
    pub scenes: Option<Vec<String>>,
    /// Repetitions of every run (default: the suite's `repetitions`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub repetitions: Option<u32>,
    /// Check the suite and list the runs (and what would be skipped, and why); render nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Print the suite's runs as jobs, one command line each (`--run I` into OUT), for a
    /// scheduler to run anywhere; render nothing.
    #[arg(long, conflicts_with_all = ["run", "collect", "dry_run"])]
    pub jobs: bool,
    /// Run only run I of the suite (in the order of `--jobs`) and write its record to
    /// OUT/runs/I.json.
    #[arg(long, conflicts_with = "collect")]
    pub run: Option<usize>,
    /// Build results.csv, results.json, the plots and summary.md in OUT from the records the
    /// jobs (`--run I`) wrote there; render no run.
    #[arg(long)]
    pub collect: bool,
    /// Between runs only wait for the GPU, without the tiny probe submission that lets wgpu
    /// free the finished run's buffers then rather than during the next run (for
    /// comparison).
    #[arg(long)]
    pub no_settle_probe: bool,
    #[command(flatten)]
    pub warm_clocks: WarmClocksArgs,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The test image.
    pub test: PathBuf,
    /// The reference image.
    pub reference: PathBuf,
    /// Write a per-pixel relMSE heatmap image (.png, .jpg; log scale, magma).
    #[arg(long)]
    pub heatmap: Option<PathBuf>,
    /// Print the metrics as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Flags that select and modify the variant; shared by every command that builds a graph.
#[derive(Args, Debug, Clone, Default)]
pub struct VariantArgs {
    /// Variant TOML file.
    #[arg(long)]
    pub variant: Option<PathBuf>,
    /// Override any variant key by its dotted path, e.g. --set shadow.rays=4.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    #[arg(long, help = shorthand::<Integrator>())]
    pub integrator: Option<String>,
    #[arg(long, help = shorthand::<Backend>())]
    pub backend: Option<String>,
    #[arg(long, help = shorthand::<Accel>())]
    pub accel: Option<String>,
    /// Shorthand for --set seed=S.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Shorthand for --set gpus=N|all: spread a GPU render over N devices.
    #[arg(long)]
    pub gpus: Option<String>,
}

impl VariantArgs {
    /// The overrides in the order they apply: --set first, then the shorthands.
    pub fn overrides(&self) -> Vec<String> {
        let mut v = self.set.clone();
        if let Some(x) = &self.integrator {
            v.push(format!("integrator=\"{x}\""));
        }
        if let Some(x) = &self.backend {
            v.push(format!("backend=\"{x}\""));
        }
        if let Some(x) = &self.accel {
            v.push(format!("accel=\"{x}\""));
        }
        if let Some(x) = self.seed {
            v.push(format!("seed={x}"));
        }
        if let Some(x) = &self.gpus {
            v.push(format!("gpus=\"{x}\""));
        }
        v
    }
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// A built-in name (cornell, cornell-teapot, furnace[:ALBEDO:LE], stress:KIND[:PARAM]), a
    /// TOML scene file, a scene folder (scene.obj + scene.mtl + camera.json) or a bare OBJ
    /// (.obj or .obj.gz).
    pub scene: String,
    #[command(flatten)]
    pub variant: VariantArgs,
    /// Samples per pixel (default 64 when --time is not given).
    #[arg(long, conflicts_with = "time")]
    pub spp: Option<u32>,
    /// Time budget in seconds (instead of --spp).
    #[arg(long)]
    pub time: Option<f64>,
    /// Film size WxH (default: the scene's).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Tonemapped 8-bit sRGB image: NAME.png, or NAME.jpg / NAME.jpeg for a JPEG (default,
    /// when neither -o nor --exr is given: SCENE.png).
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// Linear float EXR output; the name must end in .exr.
    #[arg(long)]
    pub exr: Option<PathBuf>,
    /// Render part K of N of the image (K from 0: a Slurm array's SLURM_ARRAY_TASK_ID, a
    /// Kubernetes indexed Job's JOB_COMPLETION_INDEX), with --spp and --exr: the partial
    /// EXR, its film sums (.film) and its sidecar, which `rayflow merge` joins into the
    /// one-process image, bit for bit.
    #[arg(long, requires = "exr", requires = "spp")]
    pub part: Option<crate::render::Part>,
    /// Render samples A to B (A included, B not) of every pixel, with --exr: a sample-range
    /// part (for references) whose film `rayflow merge` adds to the others' (`path` or
    /// `direct` on the CPU, as a resumed reference renders). Instead of --spp.
    #[arg(long, value_name = "A..B", value_parser = parse_sample_range, requires = "exr",
          conflicts_with_all = ["spp", "time", "part"])]
    pub samples: Option<(u32, u32)>,
    /// PNG exposure in stops.
    #[arg(long, default_value_t = 0.0)]
    pub exposure: f32,
    /// direct+cache and hybrid: also write an image (.png, .jpg) of the cache's record
    /// positions over the render (dots coloured by the cache pass that placed them).
    #[arg(long)]
    pub cache_records: Option<PathBuf>,
    /// Adaptive renders: write the samples-per-pixel map as an image (.png, .jpg; magma, log
    /// scale).
    #[arg(long)]
    pub sample_map: Option<PathBuf>,
    /// direct+cache on the GPU: build the cache N times and render with the last (the first
    /// build runs with cold shader caches and idle clocks; the earlier builds print their
    /// times).
    #[arg(long, value_name = "N", default_value_t = 1,
          value_parser = clap::value_parser!(u32).range(1..))]
    pub cache_builds: u32,
    /// direct+cache: print the lookup cost per query of each lookup structure over the
    /// cache's records, on the GPU and on one CPU thread, queried at the usable G-buffer
    /// pixels.
    #[arg(long)]
    pub lookup_cost: bool,
    #[command(flatten)]
    pub warm_clocks: WarmClocksArgs,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct GraphArgs {
    /// The scene, as for `render` (its features decide which stages stay in the graph).
    pub scene: String,
    #[command(flatten)]
    pub variant: VariantArgs,
    /// Also write Graphviz DOT to this file.
    #[arg(long)]
    pub dot: Option<PathBuf>,
}

/// Seconds: a finite number, at least 0.
pub fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("'{s}': expected seconds, a finite number >= 0")),
    }
}

/// `A..B` with A < B: samples A (included) to B (not).
pub fn parse_sample_range(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("'{s}': expected A..B with 0 <= A < B (samples A to B, B not included)");
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    let (a, b): (u32, u32) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a < b {
        Ok((a, b))
    } else {
        Err(bad())
    }
}

pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{s}': expected WxH, e.g. 256x256"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("'{s}': width is not a number"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("'{s}': height is not a number"))?;
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("'{s}': width and height must be in 1..=16384"));
    }
    Ok((w, h))
}
