//! The variant's sections (`[path]`, `[shadow]`, `[cache]`, ...): their keys, defaults and
//! range checks. Each default that was chosen by measurement says what it measured.

use rayflow_gi::cache::LookupKind;
use rayflow_pipeline::WorkDistribution;
use serde::{Deserialize, Serialize};

use super::named::{
    serde_named, ConvergenceCriterion, LightSamplerKind, SamplerKind, TraversalScheme,
};
use super::ConfigError;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PathSettings {
    /// Longest path, in bounces after the camera ray.
    pub max_depth: u32,
    /// Russian roulette on or off.
    pub rr: bool,
    /// First bounce at which roulette may end a path. Default 5, Mitsuba 3's `rr_depth`: at
    /// equal time on the GPU it is within ±10 % of 3 on the shared Cornell scenes
    /// (benches/suites/roulette.toml), and from 3 a smooth glass cube's furnace has 3.9x
    /// Mitsuba's noise (docs/conformance.md).
    pub rr_start_depth: u32,
}

impl Default for PathSettings {
    fn default() -> Self {
        PathSettings {
            max_depth: 1024,
            rr: true,
            rr_start_depth: 5,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShadowSettings {
    /// Shadow rays (light samples) per shading point.
    pub rays: u32,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        ShadowSettings { rays: 1 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TextureSettings {
    /// Camera rays read textures at the mip level of their footprint (a ray cone from the
    /// pixel's spread angle), trilinearly; off: every lookup reads level 0, bilinearly.
    pub mip: bool,
}

impl Default for TextureSettings {
    fn default() -> Self {
        TextureSettings { mip: true }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LightSettings {
    /// `lights.sampler`.
    pub sampler: LightSamplerKind,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoolSettings {
    /// Paths in flight: bounds the executor's memory, whatever the image size.
    pub paths: usize,
    /// GPU renders (path, hybrid, adaptive): exactly this many paths in flight, within no
    /// other bound (a pool over the adapter's limits is refused). 0 (the default) lets the
    /// render choose: `paths` on a software adapter or when `paths` is set away from its
    /// default, else on a hardware GPU as many as `gpu_mib` of slots hold.
    pub gpu_paths: usize,
    /// GPU memory budget for the slots, MiB: what sizes the path pool on a hardware GPU
    /// (`gpu_paths = 0`, `paths` at its default), and the most the cache's gather pass
    /// takes on the GPU. Default 2048.
    pub gpu_mib: u64,
}

impl Default for PoolSettings {
    fn default() -> Self {
        PoolSettings {
            paths: 1 << 17,
            gpu_paths: 0,
            gpu_mib: 2048,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TraversalSettings {
    pub scheme: TraversalScheme,
    /// The executor's distribution of the tracing stages' work on the GPU.
    #[serde(with = "serde_named")]
    pub distribution: WorkDistribution,
    /// Candidate leaves per ray per traverse pass in the split scheme.
    pub leaf_list: u32,
    /// The key the GPU walk had before `accel` named it: read only to say so.
    #[serde(default, skip_serializing)]
    pub layout: Option<toml::Value>,
}

impl Default for TraversalSettings {
    fn default() -> Self {
        TraversalSettings {
            scheme: TraversalScheme::Fused,
            distribution: WorkDistribution::Plain,
            leaf_list: 8,
            layout: None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SamplerSettings {
    pub kind: SamplerKind,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct GraphSettings {
    /// Stages to remove from the integrator's graph (the graph is validated after).
    pub remove: Vec<String>,
}

/// Adaptive path tracing (DESIGN §5): the tile scheduler and its convergence test. Off by
/// default: whole passes over the image. `adaptive.enabled = true` renders `path`,
/// `direct` and `hybrid` (after its cache) through the tile scheduler instead;
/// `direct+cache` has no adaptive driver and refuses it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveSettings {
    pub enabled: bool,
    /// Tile edge in pixels.
    pub tile: u32,
    /// Tiles in flight; 0 = from `memory_mb` and the path state size.
    pub tmax: u32,
    /// Memory budget for the path state of the tiles in flight, MiB.
    pub memory_mb: u32,
    /// Paths per pixel per pass at the start (doubles when few tiles stay active).
    pub rays_per_pixel: u32,
    pub max_rays_per_pixel: u32,
    /// Passes before a tile may stop.
    pub min_passes: u32,
    /// Hard cap on samples per pixel when the budget is a time (`--spp N` sets the cap).
    pub max_spp: u32,
    /// Threshold of the convergence criterion.
    pub epsilon: f32,
    pub criterion: ConvergenceCriterion,
}

impl Default for AdaptiveSettings {
    fn default() -> Self {
        AdaptiveSettings {
            enabled: false,
            tile: 16,
            tmax: 0,
            memory_mb: 256,
            rays_per_pixel: 4,
            max_rays_per_pixel: 64,
            min_passes: 4,
            max_spp: 4096,
            epsilon: 0.01,
            criterion: ConvergenceCriterion::OddEven,
        }
    }
}

impl AdaptiveSettings {
    pub(super) fn check(
        &self,
        err: &dyn Fn(&str, String) -> Result<(), ConfigError>,
    ) -> Result<(), ConfigError> {
        let ranges: [(&str, u32, u32, u32); 6] = [
            ("adaptive.tile", self.tile, 1, 256),
            ("adaptive.rays_per_pixel", self.rays_per_pixel, 1, 4096),
            (
                "adaptive.max_rays_per_pixel",
                self.max_rays_per_pixel,
                1,
                4096,
            ),
            ("adaptive.min_passes", self.min_passes, 1, 1 << 20),
            ("adaptive.max_spp", self.max_spp, 2, 1 << 24),
            ("adaptive.memory_mb", self.memory_mb, 1, 1 << 20),
        ];
        for (key, v, lo, hi) in ranges {
            if !(lo..=hi).contains(&v) {
                return err(key, format!("{v} is out of range {lo}..={hi}"));
            }
        }
        if self.max_rays_per_pixel < self.rays_per_pixel {
            return err(
                "adaptive.max_rays_per_pixel",
                format!(
                    "{} is below adaptive.rays_per_pixel = {}",
                    self.max_rays_per_pixel, self.rays_per_pixel
                ),
            );
        }
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return err(
                "adaptive.epsilon",
                format!("{} must be finite and > 0", self.epsilon),
            );
        }
        Ok(())
    }
}

/// Irradiance-cache settings (`[cache]`): lookup structure, gather sectors, radius bounds,
/// placement thresholds and the pass loop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CacheSettings {
    /// Lookup structure: `octree` (the paper's multiple-reference octree), `kdtree`
    /// (Wang et al.), `hashgrid` (multi-level hash grid of validity spheres), `brute`.
    #[serde(with = "serde_named")]
    pub lookup: LookupKind,
    /// Gather sectors: M strata in θ (uniform in cos²θ) by N in φ. Default 12×36: at equal
    /// time (hybrid, `--time 20`, 256×256 on 2 idle cores) it beat 16×48, whose gather took
    /// most of the budget, and 8×24, whose noisier records left blotches (relMSE floor).
    pub sectors_theta: u32,
    pub sectors_phi: u32,
    /// Ward's accuracy a: a record is valid where d/R + sqrt(1 − n·nᵢ) < a.
    pub accuracy: f32,
    /// Validity radius bounds, in pixel footprints at the record.
    pub rmin: f32,
    pub rmax: f32,
    /// Bounces path traced beyond the first gather hit. Default 12: beyond it the energy is
    /// 0.002 % of the image (direct+cache, cornell-teapot 256², 16 spp, mean luminance
    /// 0.146715 against 0.146718 at 32; Conference room 160×108: 0.001 %), while the
    /// roulette tail of 32 held under 1 % of the paths in 25 of its 33 bounces (0.5 % of the
    /// path segments), each bounce a round of dispatches on the GPU however few paths it has.
    pub gather_depth: u32,
    /// Shadow rays per gather hit, independent of `shadow.rays` (the render's): a record
    /// averages M×N gather paths, so several shadow rays per hit only multiply the gather's
    /// cost (Conference room on an H200, `shadow.rays=4`: the cache took 2.58 s instead of
    /// 1.69 s), while in the render they are what softens the shadows' noise.
    pub shadow_rays: u32,
    /// Russian roulette in the gather paths.
    pub gather_rr: bool,
    /// First bounce after the gather hit at which roulette may end a gather path (the
    /// render's own is `path.rr_start_depth`). Default 3. At 1 the gathers trace about a
    /// third fewer segments: the Conference room's error stays the same (160×108) or
    /// drops with the cheaper cache (1920×1200), but the bright, high-albedo Cornell
    /// teapot keeps its records' extra noise (hybrid at 256², 20 s: 9.5e-5 against 3.9e-5).
    pub gather_rr_start: u32,
    /// Cache passes repeat until the misses of a lookup pass over the G-buffer fall below
    /// this fraction of the covered pixels... Default 0.02 rather than 0.005: a lookup
    /// that misses in the render continues as a path, unbiased, so the last passes' few
    /// records mostly cost fixed per-pass work. On the CPU, `hybrid --time 20`, 0.02
    /// against 0.005: cornell-teapot 1024×768 (2 passes instead of 3) 4.6e-5 against
    /// 6.2e-5 (means over five seeds), 256² 2.9e-5 against 3.4e-5 (four), the glossy box
    /// 2.06e-4 against 2.24e-4 (two); the Conference room at 1920×1200, 100 s, 6.8e-4
    /// against 9.9e-4.
    pub miss_fraction: f32,
    /// ...or this many passes ran. The last allowed pass looks up no misses (no pass would
    /// place records at them). `max_passes = 1` is the quadtree's records alone, the
    /// paper's placement without batched insertion: a render's lookup that misses continues
    /// as a path, so it stays unbiased. On an H100, cornell-teapot at 1024×768 with 8×24
    /// sectors built its cache in one pass in 16 ms (5,875 records, 29 % of the pixels
    /// missing) against 39 ms in two with the fast cache, and `hybrid --time 0.1` gave
    /// 5.6–6.4e-4 against 4.6–4.8e-4.
    pub max_passes: u32,
    /// `hybrid` only: one-sample renders before the render proper that log where the lookup
    /// missed (points seen through glossy, mirror and glass bounces, which the G-buffer
    /// never saw) and gather them as new records, at most this many (stopping once misses
    /// fall below `miss_fraction` of the lookups). Default 0: a miss continues as a path,
    /// unbiased, and on the CPU (2 cores, `--spp 32`) these passes cost more than they
    /// saved — the Conference room at 160×108 took 16.1 s to relMSE 3.4e-3 with them
    /// (+7,052 records) against 6.7 s to 1.2e-3 without; cornell-teapot 256², 16 spp, 7.95 s
    /// to 5.4e-4 against 5.81 s to 5.7e-4.
    pub render_miss_passes: u32,
    /// Placement quadtree: initial quad side and smallest quad, in pixels; 0 scales them
    /// with the film ([`CacheSettings::top_quad`], [`CacheSettings::min_quad`]). Defaults:
    /// 32 (the paper's) and 0. A film-scaled initial quad (`quad_size = 0`: 64 at
    /// 1024×768, 128 at 1920×1200) is cheaper on the teapot but on the Conference room
    /// leaves a floor that more samples never lower: `hybrid --time 2` on one H200 at
    /// 1000×676 against a 4096-spp reference, 4.9e-4 and 2.5e-3 (seeds 0, 2) with the
    /// scaled quads against 8.0e-5, 1.1e-4 and 1.1e-4 (seeds 0, 2, 3) with 32; at
    /// 1920×1200 (`shadow.rays=4`) 2.1e-3 at 2 s against 4.0e-4 and 3.8e-4 at 1 s.
    pub quad_size: u32,
    pub quad_min: u32,
    /// Subdivide where a quad corner lies more than this many pixel footprints off another
    /// corner's tangent plane, or normals differ by more than 1 − cos.
    pub position_threshold: f32,
    pub normal_threshold: f32,
    /// Ward's behind test tolerance, in validity radii.
    pub behind_tolerance: f32,
    /// A gathered record whose irradiance has an estimated relative standard error above
    /// this (from the spread of neighbouring sectors: about 1 when one gather path carries
    /// the record) is not used: its pixels miss, so the next pass places a record there with
    /// fresh gather paths, or the render path-traces them. Interpolation spreads a record's
    /// error over its whole validity radius and every sample of the render reuses it, so a
    /// record resting on a few bright paths becomes a speck that never averages away.
    /// 0 disables the test.
    pub max_rel_error: f32,
    /// `hybrid` only, per pixel: from sample `final_gather_from` on the cache is looked up
    /// one diffuse bounce deeper (the first bounce is sampled: final gathering), and from
    /// `path_from` on not at all (path tracing). The film averages every sample, so what
    /// the cache got wrong in the early samples fades as 1/n while the noise falls as 1/√n:
    /// the image converges to the unbiased answer, where a cache used at every sample keeps
    /// its error however long the render runs. 0: never. Defaults 0 and 512. On the CPU the
    /// final-gather samples cost more than path's (a lookup costs about three rays there):
    /// the glossy box at 256², 64 spp, 4.2e-3 in 27.9 s against `hybrid`'s 1.2e-3 in 18.5 s
    /// and `path`'s 8.1e-3 in 13.9 s. The hand-off's point trades the middle budgets against
    /// the longest: on an H100, cornell-teapot 1024×768 at 1 s reached 2.1e-5 with 512 and
    /// 5.7e-5 with 256. On the GPU the samples from `path_from` on run through `path`'s own
    /// graph; see docs/hybrid.md.
    pub final_gather_from: u32,
    pub path_from: u32,
    /// `hybrid` under a time budget: the most of it the cache build may take. Gathering
    /// stops between batches once this share is spent, keeping the records gathered so
    /// far; pixels without one are path traced. Default 0.5: the Conference room's cache
    /// takes 0.5 s on an H100, and without the limit every budget under it rendered one
    /// sample per pixel after the build.
    pub budget_share: f32,
}

impl Default for CacheSettings {
    fn default() -> Self {
        CacheSettings {
            lookup: LookupKind::Octree,
            sectors_theta: 12,
            sectors_phi: 36,
            accuracy: 0.4,
            rmin: 2.0,
            rmax: 64.0,
            gather_depth: 12,
            shadow_rays: 1,
            gather_rr: true,
            gather_rr_start: 3,
            miss_fraction: 0.02,
            max_passes: 8,
            render_miss_passes: 0,
            quad_size: 32,
            quad_min: 0,
            position_threshold: 8.0,
            normal_threshold: 0.02,
            behind_tolerance: 0.05,
            max_rel_error: 0.25,
            final_gather_from: 0,
            path_from: 512,
            budget_share: 0.5,
        }
    }
}

/// Rows (of the film's shorter side) per unit of [`CacheSettings::film_scale`].
pub const CACHE_SCALE_ROWS: u32 = 300;

/// The placement's initial quad, in pixels, per unit of [`CacheSettings::film_scale`]
/// (`cache.quad_size = 0`), and the largest `quad_min` that goes with it.
pub const CACHE_QUAD_PER_SCALE: u32 = 32;

impl CacheSettings {
    /// The placement's scale for a film of `width`×`height`: 1 up to 300 pixels on the
    /// shorter side, then one more per 300. Record spacing in pixels is what the quadtree
    /// and the miss thinning control, and a record's gather costs the same M×N paths at
    /// any resolution, so at fixed pixel spacings the cache grows with the pixel count
    /// while the detail it resolves only gets finer in world space: the Conference room at
    /// 1920×1200 placed 129k first-pass records with 2-pixel quads against 17k with 8-pixel
    /// ones, for misses of 16.5 % against 18.9 % (CPU).
    pub fn film_scale(width: u32, height: u32) -> u32 {
        (width.min(height) / CACHE_SCALE_ROWS).max(1)
    }

    /// The placement's initial quad: `quad_size`, or for 0 32 pixels per
    /// [`film_scale`](Self::film_scale) (32 up to 599 rows, 64 at 1024×768, 128 at
    /// 1920×1200). Flat regions keep the initial quads' records, so at a fixed 32 pixels
    /// their count grows with the pixel count: cornell-teapot at 1024×768 (CPU,
    /// `hybrid --time 8` / `--time 20`, seeds 0 and 1) placed 19.4k records in 5.2–6.2 s
    /// with 32-pixel quads for 8.3–9.5e-4 / 4.4–5.8e-5, and 11.2k in 3.3–3.4 s with 64 for
    /// 4.5e-4 / 4.2–4.4e-5. But sparse first records let a few noisy ones dominate a
    /// lookup, which is why `quad_size` defaults to 32 (see there).
    pub fn top_quad(&self, width: u32, height: u32) -> u32 {
        if self.quad_size > 0 {
            self.quad_size
        } else {
            (CACHE_QUAD_PER_SCALE * Self::film_scale(width, height)).min(1024)
        }
    }

    /// The smallest placement quad: `quad_min`, or for 0 two pixels per [`film_scale`](Self::film_scale)
    /// (2 up to 599 rows, 8 at 1920×1200), never more than the initial quad.
    pub fn min_quad(&self, width: u32, height: u32) -> u32 {
        let wanted = if self.quad_min > 0 {
            self.quad_min
        } else {
            2 * Self::film_scale(width, height)
        };
        wanted.min(self.top_quad(width, height))
    }

    /// The screen cell within which a cache pass's misses are thinned to one new record:
    /// the initial quad / 8 after the first pass, halving with each further one, down to one
    /// pixel per [`film_scale`](Self::film_scale) (1 below 600 rows, 4 at 1920×1200) while
    /// `quad_min` is auto.
    pub fn miss_spacing(&self, pass: u32, width: u32, height: u32) -> u32 {
        let floor = if self.quad_min > 0 {
            1
        } else {
            Self::film_scale(width, height)
        };
        (self.top_quad(width, height) >> (pass + 3).min(31)).max(floor)
    }

    pub(super) fn check(
        &self,
        err: &dyn Fn(&str, String) -> Result<(), ConfigError>,
    ) -> Result<(), ConfigError> {
        let m = self.sectors_theta * self.sectors_phi.max(1);
        if !(1..=256).contains(&self.sectors_theta) || !(3..=1024).contains(&self.sectors_phi) {
            return err(
                "cache.sectors_theta",
                format!(
                    "{}×{} sectors: theta must be in 1..=256 and phi in 3..=1024",
                    self.sectors_theta, self.sectors_phi
                ),
            );
        }
        if m > 65536 {
            return err(
                "cache.sectors_phi",
                format!("{m} sectors per record is more than 65536"),
            );
        }
        if !(self.accuracy > 0.0 && self.accuracy <= 4.0) {
            return err(
                "cache.accuracy",
                format!("{} is out of range (0, 4]", self.accuracy),
            );
        }
        if !(self.rmin > 0.0
            && self.rmin.is_finite()
            && self.rmax >= self.rmin
            && self.rmax.is_finite())
        {
            return err(
                "cache.rmin",
                format!(
                    "need 0 < rmin <= rmax (finite), got rmin {} rmax {}",
                    self.rmin, self.rmax
                ),
            );
        }
        if self.gather_depth > 1024 {
            return err(
                "cache.gather_depth",
                format!("{} is out of range 0..=1024", self.gather_depth),
            );
        }
        if self.gather_rr_start > 1024 {
            return err(
                "cache.gather_rr_start",
                format!("{} is out of range 0..=1024", self.gather_rr_start),
            );
        }
        if !(1..=64).contains(&self.shadow_rays) {
            return err(
                "cache.shadow_rays",
                format!("{} is out of range 1..=64", self.shadow_rays),
            );
        }
        if !(0.0..=1.0).contains(&self.miss_fraction) {
            return err(
                "cache.miss_fraction",
                format!("{} is out of range [0, 1]", self.miss_fraction),
            );
        }
        if !(1..=64).contains(&self.max_passes) {
            return err(
                "cache.max_passes",
                format!("{} is out of range 1..=64", self.max_passes),
            );
        }
        if self.render_miss_passes > 64 {
            return err(
                "cache.render_miss_passes",
                format!("{} is out of range 0..=64", self.render_miss_passes),
            );
        }
        // With an automatic initial quad, quad_min may not exceed the smallest films' one.
        if self.quad_size > 1024 || self.quad_min > self.top_quad(1, 1) {
            return err(
                "cache.quad_size",
                format!(
                    "need quad_min <= quad_size <= 1024 (0: auto; with quad_size auto, quad_min <= {CACHE_QUAD_PER_SCALE}), got {} and {}",
                    self.quad_min, self.quad_size
                ),
            );
        }
        if self.path_from > 0 && self.final_gather_from > self.path_from {
            return err(
                "cache.final_gather_from",
                format!(
                    "{} is after cache.path_from {} (0 turns either off)",
                    self.final_gather_from, self.path_from
                ),
            );
        }
        if !(self.budget_share > 0.0 && self.budget_share <= 1.0) {
            return err(
                "cache.budget_share",
                format!("{} is out of range (0, 1]", self.budget_share),
            );
        }
        if !(self.max_rel_error >= 0.0 && self.max_rel_error.is_finite()) {
            return err(
                "cache.max_rel_error",
                format!("{} must be finite and >= 0", self.max_rel_error),
            );
        }
        if !(self.position_threshold > 0.0
            && self.normal_threshold >= 0.0
            && self.behind_tolerance >= 0.0)
        {
            return err(
                "cache.position_threshold",
                "position_threshold must be > 0, normal_threshold and behind_tolerance >= 0".into(),
            );
        }
        Ok(())
    }
}
