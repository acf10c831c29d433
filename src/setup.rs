//! What the command line sets for every render of the process beyond the variant: how GPU
//! contexts are opened (adapter, lowered limits, logical devices), the GPU executor's
//! options, the clock warm-up before timed GPU loops, and the `direct+cache` timing
//! instruments.
//!
//! The binary builds a [`Setup`] from its flags and [`install`]s it before any command
//! runs; a caller that never installs one (the tests, the examples) gets
//! [`Setup::default`]. It is process-wide, not an argument, because the render drivers
//! open their GPU contexts and executors far below the command that parsed the flags, and
//! `rayflow bench` shares one GPU context between all its runs.

use std::sync::RwLock;

use rayflow_pipeline::gpu::{ContextOptions, GpuOptions};

use crate::cli::{Cli, Command};

pub use crate::render_gpu::{ClockWarmup, WarmClocksWhen};

#[derive(Clone, Debug)]
pub struct Setup {
    /// How GPU contexts are opened.
    pub context: ContextOptions,
    /// The GPU executor's options. Each render sets `distribution` from its variant
    /// (`traversal.distribution`).
    pub executor: GpuOptions,
    /// The clock warm-up before timed GPU loops.
    pub warm_clocks: ClockWarmup,
    /// `direct+cache` on the GPU: build the cache this many times and render with the last
    /// (the first build runs with cold shader caches and idle clocks; each earlier build
    /// prints its times). Default 1.
    pub cache_builds: u32,
    /// `direct+cache`: print the lookup cost per query of each lookup structure over the
    /// cache's records, on the GPU and on one CPU thread.
    pub lookup_cost: bool,
}

impl Default for Setup {
    fn default() -> Self {
        Setup {
            context: ContextOptions::default(),
            executor: GpuOptions::default(),
            warm_clocks: ClockWarmup::default(),
            cache_builds: 1,
            lookup_cost: false,
        }
    }
}

impl Setup {
    /// The process setup the command line gives: the global `--gpu-*` flags, and the clock
    /// warm-up and cache instruments of `render` / `bench`.
    pub fn from_cli(cli: &Cli) -> Setup {
        let g = &cli.gpu;
        let defaults = GpuOptions::default();
        let executor = GpuOptions {
            trusted_shaders: g.gpu_trusted_shaders,
            uninitialised_private: if g.gpu_uninit_stack {
                vec![rayflow_kernels::gpu::WALK_STACK_VAR]
            } else {
                Vec::new()
            },
            timestamps: g.gpu_timestamps,
            clear_slots: !g.gpu_no_clear_slots,
            bounces_per_sync: g.gpu_bounces_per_sync.unwrap_or(defaults.bounces_per_sync),
            persistent_groups: g
                .gpu_persistent_groups
                .unwrap_or(defaults.persistent_groups),
            ..defaults
        };
        let mut s = Setup {
            context: ContextOptions {
                adapter: g.gpu_adapter.clone(),
                max_binding: g.gpu_max_binding,
                max_buffer: g.gpu_max_buffer,
                logical_devices: g.gpu_logical_devices,
            },
            executor,
            ..Setup::default()
        };
        let warm = match &cli.command {
            Command::Render(a) => {
                s.cache_builds = a.cache_builds;
                s.lookup_cost = a.lookup_cost;
                Some(&a.warm_clocks)
            }
            Command::Bench(a) => Some(&a.warm_clocks),
            _ => None,
        };
        if let Some(w) = warm {
            s.warm_clocks = ClockWarmup {
                when: w.warm_clocks,
                min_s: w.warm_clocks_min,
                max_s: w.warm_clocks_max,
            };
        }
        s
    }
}

static SETUP: RwLock<Option<Setup>> = RwLock::new(None);

/// Make `setup` the process's (replacing any installed before).
pub fn install(setup: Setup) {
    let mut g = SETUP.write().unwrap_or_else(|e| e.into_inner());
    *g = Some(setup);
}

/// The installed setup, or the defaults.
pub fn current() -> Setup {
    SETUP
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .clone()
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    fn setup(args: &[&str]) -> Setup {
        let cli = Cli::try_parse_from(args).expect("the flags parse");
        Setup::from_cli(&cli)
    }

    #[test]
    fn no_flags_give_the_defaults() {
        let s = setup(&["rayflow", "render", "cornell"]);
        let d = Setup::default();
        assert_eq!(s.context, d.context);
        assert_eq!(s.warm_clocks, d.warm_clocks);
        assert_eq!((s.cache_builds, s.lookup_cost), (1, false));
        let (e, de) = (&s.executor, &d.executor);
        assert_eq!(
            (e.trusted_shaders, e.timestamps, e.clear_slots),
            (de.trusted_shaders, de.timestamps, de.clear_slots)
        );
        assert_eq!(
            (e.bounces_per_sync, e.persistent_groups),
            (de.bounces_per_sync, de.persistent_groups)
        );
    }

    #[test]
    fn global_gpu_flags_reach_the_context_and_executor_options_before_or_after_the_command() {
        let s = setup(&[
            "rayflow",
            "--gpu-adapter",
            "llvmpipe",
            "render",
            "cornell",
            "--gpu-max-binding",
            "4096",
            "--gpu-max-buffer",
            "8192",
            "--gpu-logical-devices",
            "--gpu-trusted-shaders",
            "--gpu-uninit-stack",
            "--gpu-timestamps",
            "--gpu-no-clear-slots",
            "--gpu-bounces-per-sync",
            "16",
            "--gpu-persistent-groups",
            "64",
        ]);
        assert_eq!(
            s.context,
            ContextOptions {
                adapter: Some("llvmpipe".into()),
                max_binding: Some(4096),
                max_buffer: Some(8192),
                logical_devices: true,
            }
        );
        let e = &s.executor;
        assert!(e.trusted_shaders && e.timestamps && !e.clear_slots);
        assert_eq!(
            e.uninitialised_private,
            [rayflow_kernels::gpu::WALK_STACK_VAR]
        );
        assert_eq!((e.bounces_per_sync, e.persistent_groups), (16, 64));
        // Global flags apply to every command.
        let s = setup(&[
            "rayflow",
            "bench",
            "suite.toml",
            "--gpu-adapter",
            "x",
            "--dry-run",
        ]);
        assert_eq!(s.context.adapter.as_deref(), Some("x"));
    }

    #[test]
    fn instrument_flags_reach_the_setup_and_bad_values_are_refused() {
        let s = setup(&[
            "rayflow",
            "render",
            "cornell",
            "--cache-builds",
            "3",
            "--lookup-cost",
            "--warm-clocks",
            "always",
            "--warm-clocks-min",
            "0.5",
            "--warm-clocks-max",
            "2",
        ]);
        assert_eq!((s.cache_builds, s.lookup_cost), (3, true));
        assert_eq!(
            s.warm_clocks,
            ClockWarmup {
                when: WarmClocksWhen::Always,
                min_s: 0.5,
                max_s: 2.0,
            }
        );
        let s = setup(&[
            "rayflow",
            "bench",
            "s.toml",
            "--warm-clocks",
            "never",
            "--dry-run",
        ]);
        assert_eq!(s.warm_clocks.when, WarmClocksWhen::Never);
        for bad in [
            &["rayflow", "render", "cornell", "--cache-builds", "0"][..],
            &[
                "rayflow",
                "render",
                "cornell",
                "--gpu-bounces-per-sync",
                "0",
            ],
            &[
                "rayflow",
                "render",
                "cornell",
                "--gpu-bounces-per-sync",
                "1025",
            ],
            &["rayflow", "render", "cornell", "--warm-clocks-min", "-1"],
            &["rayflow", "render", "cornell", "--warm-clocks", "sometimes"],
            &["rayflow", "render", "cornell", "--gpu-max-binding", "lots"],
        ] {
            assert!(Cli::try_parse_from(bad).is_err(), "{bad:?} parsed");
        }
    }
}
