//! The slots of the path-tracing pipelines, declared once for both executors.

use rayflow_pipeline::{col, uses, Capacity, ElemType::*, SlotDecl, SlotUse};

pub const WORK: &str = "work";
pub const LIVE: &str = "live";
pub const RAYS: &str = "rays";
pub const HITS: &str = "hits";
pub const SURFACE: &str = "surface";
pub const PATHS: &str = "paths";
pub const SHADOW_RAYS: &str = "shadow_rays";
pub const FILM: &str = "film";
/// Per-path multiplicity name of the shadow-ray slot (shadow rays per shading point).
pub const SHADOW_PER_PATH: &str = "shadow";

/// Counters every pipeline reports.
pub const COUNT_RAYS: &str = "rays_traced";
pub const COUNT_SHADOW_RAYS: &str = "shadow_rays_traced";
pub const COUNT_BAD_SAMPLES: &str = "bad_samples_dropped";
pub const COUNT_PATHS: &str = "paths";

pub fn declarations() -> Vec<SlotDecl> {
    let mut work = SlotDecl::queue(WORK, Capacity::PathPool);
    // items: pixel index; sample: the pixel's sample index.
    work.columns.push(col("sample", U32));
    vec![
        work,
        SlotDecl::queue(LIVE, Capacity::PathPool),
        SlotDecl::stream(
            RAYS,
            Capacity::PathPool,
            &[col("origin_tmin", Vec4F32), col("dir_tmax", Vec4F32)],
        ),
        SlotDecl::stream(
            HITS,
            Capacity::PathPool,
            &[col("t", F32), col("prim", U32), col("bary", Vec2F32)],
        ),
        SlotDecl::stream(
            SURFACE,
            Capacity::PathPool,
            &[
                // position.w: the hit's t; geo_normal.w: the hit triangle's largest
                // absolute vertex coordinate (intersect's tri_scale), the scale the
                // offsets of rays spawned there cover.
                col("position", Vec4F32),
                col("geo_normal", Vec4F32),
                col("shading_normal", Vec4F32),
                col("material", U32),
            ],
        ),
        SlotDecl::stream(
            PATHS,
            Capacity::PathPool,
            &[
                col("throughput", Vec4F32),
                // Product of η² (η = n_t / n_i) over the path's refractions: throughput ×
                // eta_scale is what the roulette judges (material.rs survival_probability),
                // so a path inside glass is not judged by the 1/η² its radiance carries.
                col("eta_scale", F32),
                col("radiance", Vec4F32),
                col("pixel", U32),
                col("sample", U32),
                col("depth", U32),
                col("flags", U32),
                col("bsdf_pdf", F32),
                // Shutter time of the path (motion.rs): every ray of the path sees the
                // scene at it.
                col("time", F32),
                // Shading normal of the vertex the path's ray left, packed
                // (frame.rs pack_normal; NO_NORMAL for a camera ray): the light BVH's
                // selection pmf for the MIS weight at an emitter hit needs it.
                col("prev_normal", U32),
            ],
        ),
        SlotDecl::stream(
            SHADOW_RAYS,
            Capacity::PerPath(SHADOW_PER_PATH),
            &[
                col("origin_tmin", Vec4F32),
                col("dir_tmax", Vec4F32),
                col("light", Vec4F32),
                col("occluded", U32),
            ],
        ),
        SlotDecl::stream(
            FILM,
            Capacity::Pixels,
            &[
                col("sum", Vec4F32),
                col("sum_odd", Vec4F32),
                col("sum_even", Vec4F32),
                col("count", U32),
            ],
        ),
    ]
}

pub const fn u4(slot: &'static str, column: &'static str) -> SlotUse {
    uses(slot, column, Vec4F32)
}
pub const fn u1(slot: &'static str, column: &'static str) -> SlotUse {
    uses(slot, column, U32)
}
pub const fn f1(slot: &'static str, column: &'static str) -> SlotUse {
    uses(slot, column, F32)
}
pub const fn f2(slot: &'static str, column: &'static str) -> SlotUse {
    uses(slot, column, Vec2F32)
}
pub const fn queue(slot: &'static str) -> SlotUse {
    uses(slot, "items", U32)
}

/// Path flag bits.
pub mod flags {
    /// The last bounce was a delta lobe: an emitter hit next counts fully (no MIS).
    pub const SPECULAR: u32 = 1;
    /// The path has ended (kept in the pool until the store stage).
    pub const DONE: u32 = 2;
}

// Irradiance-cache slots. Declared apart from `declarations()` so the graphs
// without a cache allocate nothing for them.

/// Per pixel: first-hit position (w: pixel footprint), normals facing the camera, material.
pub const GBUFFER: &str = "gbuffer";
/// Per gather record of a batch (driver input): position (w: footprint), shading and
/// geometric normals facing the gathered side, the record's sampler id.
pub const GATHER_POINTS: &str = "gather_points";
/// Per gather path: distance to the first gather hit (infinite for a miss).
pub const GATHER_HITS: &str = "gather_hits";
/// Per gather record of a batch: irradiance (w: harmonic mean distance) and the rotation
/// and translation gradients of each channel. Capacity `Pixels`: see cache_declarations.
pub const GATHERED: &str = "gathered";
/// Per camera path: 1 where the cache lookup found no valid record.
pub const CACHE_QUERIES: &str = "cache_queries";
pub const COUNT_CACHE_LOOKUPS: &str = "cache_lookups";
pub const COUNT_CACHE_MISSES: &str = "cache_misses";

/// The counters of a render with the cache (the CPU store's and the GPU's statistics): rays,
/// shadow rays, bad samples, paths, cache lookups and misses.
pub const CACHE_COUNTERS: &[&str] = &[
    COUNT_RAYS,
    COUNT_SHADOW_RAYS,
    COUNT_BAD_SAMPLES,
    COUNT_PATHS,
    COUNT_CACHE_LOOKUPS,
    COUNT_CACHE_MISSES,
];

pub fn cache_declarations() -> Vec<SlotDecl> {
    vec![
        SlotDecl::stream(
            GBUFFER,
            Capacity::Pixels,
            &[
                col("position", Vec4F32),
                col("shading_normal", Vec4F32),
                col("geo_normal", Vec4F32),
                col("material", U32),
            ],
        ),
        // Per record, like `gathered` (capacity `Pixels` = records per batch): at one
        // element per path its 52 B were a sixth of a gather path's 292 B, enough to keep a
        // 2^23-path gather batch out of the 2 GiB slot budget.
        SlotDecl::stream(
            GATHER_POINTS,
            Capacity::Pixels,
            &[
                col("position", Vec4F32),
                col("shading_normal", Vec4F32),
                col("geo_normal", Vec4F32),
                col("id", U32),
            ],
        ),
        SlotDecl::stream(GATHER_HITS, Capacity::PathPool, &[col("distance", F32)]),
        // One element per record of a batch: the gather drivers size `pixels` (unused
        // otherwise by the gather graph) to the records per batch, so reading the results
        // back moves records, not the whole path pool (cache_build/cpu.rs, cache_build/gpu.rs).
        SlotDecl::stream(
            GATHERED,
            Capacity::Pixels,
            &[
                col("irradiance", Vec4F32),
                col("rot_r", Vec4F32),
                col("rot_g", Vec4F32),
                col("rot_b", Vec4F32),
                col("trans_r", Vec4F32),
                col("trans_g", Vec4F32),
                col("trans_b", Vec4F32),
            ],
        ),
        SlotDecl::stream(CACHE_QUERIES, Capacity::PathPool, &[col("miss", U32)]),
    ]
}

/// What a stage that starts paths writes: the first rays, the path state, and the live
/// queue (camera raygen and the cache's gather raygen).
pub fn path_start_writes() -> Vec<SlotUse> {
    vec![
        u4(RAYS, "origin_tmin"),
        u4(RAYS, "dir_tmax"),
        u4(PATHS, "throughput"),
        f1(PATHS, "eta_scale"),
        u4(PATHS, "radiance"),
        u1(PATHS, "pixel"),
        u1(PATHS, "sample"),
        u1(PATHS, "depth"),
        u1(PATHS, "flags"),
        f1(PATHS, "bsdf_pdf"),
        f1(PATHS, "time"),
        u1(PATHS, "prev_normal"),
        queue(LIVE),
    ]
}

// Split traversal (traversal.scheme = "split"): declared apart from `declarations()` so the
// fused graphs allocate nothing for them.

/// Queue of rays with a fresh leaf list to test (traverse -> intersect).
pub const LEAF_QUEUE: &str = "leaf_queue";
/// Queue of rays whose walk is unfinished (intersect -> requeue -> traverse).
pub const TRAV_PENDING: &str = "trav_pending";
/// Per path: the saved walk, `2 * WALK_SIZE` words (the layout module's WALK_SIZE vec2s).
pub const WALKS: &str = "walks";
/// Per path: the candidate leaves of the last traverse round, 2 words (first, count) each.
pub const LEAVES: &str = "leaves";
/// Per path: leaves in the list (low 16 bits) and [`split::WALK_DONE`].
pub const TRAV: &str = "trav";
/// Per-path multiplicities of [`WALKS`] and [`LEAVES`] (words per path).
pub const WALK_WORDS_PER_PATH: &str = "walk_words";
pub const LEAF_WORDS_PER_PATH: &str = "leaf_words";

/// Bits of the split scheme's per-path words and queue items.
pub mod split {
    /// `trav.leaf_count`: the walk has ended (no leaf is left after this list).
    pub const WALK_DONE: u32 = 1 << 31;
    /// A live-queue item whose walk goes on (set by requeue): traverse restores the walk.
    pub const CONTINUE: u32 = 1 << 31;
}

pub fn split_declarations() -> Vec<SlotDecl> {
    vec![
        SlotDecl::queue(LEAF_QUEUE, Capacity::PathPool),
        SlotDecl::queue(TRAV_PENDING, Capacity::PathPool),
        SlotDecl::stream(
            WALKS,
            Capacity::PerPath(WALK_WORDS_PER_PATH),
            &[col("words", U32)],
        ),
        SlotDecl::stream(
            LEAVES,
            Capacity::PerPath(LEAF_WORDS_PER_PATH),
            &[col("words", U32)],
        ),
        SlotDecl::stream(TRAV, Capacity::PathPool, &[col("leaf_count", U32)]),
    ]
}

/// Material id a surface record holds for a ray that hit nothing (the `hit` slot's
/// `material` column): every stage reading hits tests for it.
pub const NO_MATERIAL: u32 = u32::MAX;
