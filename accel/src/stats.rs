//! Build statistics reported by every backend.

/// What a backend reports about itself.
///
/// * `build_ms`: wall time of the whole build (validation, obvhs, flattening), milliseconds.
/// * `bytes`: size of the traversal data (nodes + triangles; padding included).
/// * `nodes`: number of nodes (inner + leaves; layout padding excluded); `leaves` of them leaves.
/// * `max_depth`: deepest leaf, root = 0.
/// * `sah_cost`: `Σ_inner A(n)/A(root) · C_trav + Σ_leaf A(l)/A(root) · N(l) · C_isect` with
///   `C_trav = C_isect = 1` and `A` the box surface area (all ratios 1 for a root of zero area).
///   The brute-force backend reports `triangles` (one "leaf" holding everything).
/// * `triangles`: number of input triangles.
/// * `cpu_bytes`: extra memory of CPU-only traversal structures (the BVH2's 4-wide view),
///   not part of `bytes`.
/// * `build_phases`: wall milliseconds of the build's phases in order (empty where a backend
///   does not time them), so a build's time can be attributed.
#[derive(Clone, Debug, Default)]
pub struct AccelStats {
    pub backend: String,
    pub build_ms: f64,
    pub bytes: usize,
    pub nodes: usize,
    pub leaves: usize,
    pub max_depth: u32,
    pub sah_cost: f32,
    pub triangles: usize,
    pub cpu_bytes: usize,
    pub build_phases: Vec<(&'static str, f64)>,
}

impl std::fmt::Display for AccelStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: {} tris, build {:.2} ms, {:.2} MiB (+{:.2} CPU), {} nodes ({} leaves), depth {}, SAH {:.2}",
            self.backend,
            self.triangles,
            self.build_ms,
            self.bytes as f64 / (1024.0 * 1024.0),
            self.cpu_bytes as f64 / (1024.0 * 1024.0),
            self.nodes,
            self.leaves,
            self.max_depth,
            self.sah_cost
        )?;
        if !self.build_phases.is_empty() {
            let phases: Vec<String> = self
                .build_phases
                .iter()
                .map(|(name, ms)| format!("{name} {ms:.1}"))
                .collect();
            write!(f, " [ms: {}]", phases.join(", "))?;
        }
        Ok(())
    }
}
