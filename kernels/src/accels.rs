//! The accel registry: one entry per value of the variant's `accel` key, and each entry is
//! the whole accel: the structure the CPU builds and traces ([`AccelKind`], from
//! rayflow-accel) and, where the accel runs on the GPU, its walk ([`GpuWalk`]): the tables
//! the structure is laid out as, the WGSL module that walks them and the stack that walk
//! needs. Everything that takes an accel (the CPU session, the GPU upload, the shader
//! library, the bench, the help texts, the tests that loop over every accel) reads it here,
//! so a new accel is a variant of [`Accel`] and its arm in [`Accel::entry`].
//!
//! On the GPU a walk is a WGSL module that exports the walk interface described at the top
//! of bvh2.wgsl; accel.wgsl builds the closest-hit and any-hit queries on it, and the split
//! scheme saves and restores it.

use std::borrow::Cow;

use rayflow_accel::{AccelKind, Bvh2Node, TriVerts};

use crate::gpu::{cwbvh, kdtree, threaded};
use crate::resources::SceneResources;

crate::named_enum! {
    /// The variant's `accel`: the structure and, on the GPU, how it is laid out and walked.
    pub enum Accel: "accel" {
        /// BVH2 (obvhs' fast PLOC build); the GPU walks it near child first with a stack.
        #[default]
        Bvh2 = "bvh2" | "bvh2-fast" | "bvh2_fast" | "bvh2fast",
        /// BVH2 with spatial splits (obvhs' slow build); the GPU walks it with a stack.
        Bvh2Hq = "bvh2-hq" | "bvh2_hq" | "bvh2hq",
        /// The fast BVH2, walked on the GPU without a stack by escape indices (Thrane).
        Bvh2Stackless = "bvh2-stackless",
        /// The spatial-split BVH2, walked on the GPU by escape indices.
        Bvh2HqStackless = "bvh2-hq-stackless",
        /// obvhs' compressed wide BVH8 on the GPU (Ylitie et al. 2017), built from the
        /// triangles; the CPU traces the fast BVH2 the same builder starts from.
        Cwbvh = "cwbvh",
        /// The SAH kd-tree (Wald & Havran), triangles referenced by their boxes.
        Kdtree = "kdtree" | "kd-tree" | "kd",
        /// The SAH kd-tree with perfect splits (triangles clipped to the cells).
        KdtreeClip = "kdtree-clip" | "kdtree_clip" | "kd-tree-clip",
        /// Every triangle for every ray (the reference); CPU only.
        Brute = "brute" | "brute-force" | "brute_force",
    }
}

/// What one accel is.
#[derive(Debug)]
pub struct AccelEntry {
    /// The structure the CPU builds and traces (`rayflow_accel::build_accel`).
    pub cpu: AccelKind,
    /// How the GPU walks it; None: CPU only.
    pub gpu: Option<&'static GpuWalk>,
}

/// How an accel runs on the GPU.
#[derive(Debug)]
pub struct GpuWalk {
    /// The walk's WGSL module, by name and source: the walk interface of bvh2.wgsl.
    pub module: &'static str,
    pub wgsl: &'static str,
    /// Stack entries the walk needs at most for any tree the accel builds (0: none).
    pub max_stack: u32,
    /// Lays the scene's accel out for the walk: `bvh_nodes` words, `bvh_tris`, the slab
    /// test's dilation scale and the stack this tree needs.
    pub tables: for<'a> fn(&'a SceneResources) -> Result<LayoutTables<'a>, String>,
    /// Whether a scene with instances can run over it: the two-level walk
    /// (two_level.wgsl) walks its meshes with this module.
    pub instances: bool,
}

/// What a walk's tables hold ([`GpuWalk::tables`]): borrowed from the accel where it holds
/// them as the walk reads them (a BVH2 walked with a stack), so the host keeps no second copy.
pub struct LayoutTables<'a> {
    pub node_words: Cow<'a, [[u32; 4]]>,
    pub tris: Cow<'a, [TriVerts]>,
    /// The slab test's dilation scale.
    pub scene_abs_max: f32,
    /// The walk's stack depth for this tree.
    pub walk_stack: u32,
}

impl Accel {
    /// The accel's registry entry.
    pub fn entry(self) -> &'static AccelEntry {
        match self {
            Accel::Bvh2 => &AccelEntry {
                cpu: AccelKind::Bvh2Fast,
                gpu: Some(&STACK),
            },
            Accel::Bvh2Hq => &AccelEntry {
                cpu: AccelKind::Bvh2Hq,
                gpu: Some(&STACK),
            },
            Accel::Bvh2Stackless => &AccelEntry {
                cpu: AccelKind::Bvh2Fast,
                gpu: Some(&STACKLESS),
            },
            Accel::Bvh2HqStackless => &AccelEntry {
                cpu: AccelKind::Bvh2Hq,
                gpu: Some(&STACKLESS),
            },
            Accel::Cwbvh => &AccelEntry {
                cpu: AccelKind::Bvh2Fast,
                gpu: Some(&CWBVH),
            },
            Accel::Kdtree => &AccelEntry {
                cpu: AccelKind::KdTree,
                gpu: Some(&KDTREE),
            },
            Accel::KdtreeClip => &AccelEntry {
                cpu: AccelKind::KdTreeClip,
                gpu: Some(&KDTREE),
            },
            Accel::Brute => &AccelEntry {
                cpu: AccelKind::Brute,
                gpu: None,
            },
        }
    }

    /// The structure the CPU builds.
    pub fn cpu(self) -> AccelKind {
        self.entry().cpu
    }

    /// The GPU walk, or an error that names the accels that have one.
    pub fn gpu_walk(self) -> Result<&'static GpuWalk, String> {
        self.entry().gpu.ok_or_else(|| {
            format!(
                "accel '{self}' has no GPU walk (it runs on the CPU only); the GPU takes {}",
                Accel::on_gpu()
                    .map(|a| a.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
    }

    /// The accels the GPU can walk.
    pub fn on_gpu() -> impl Iterator<Item = Accel> {
        Accel::ALL
            .iter()
            .copied()
            .filter(|a| a.entry().gpu.is_some())
    }

    /// One accel per distinct GPU walk (the first in [`Accel::ALL`]): what a test or study
    /// runs to cover every walk once.
    pub fn one_per_walk() -> Vec<Accel> {
        let mut out: Vec<Accel> = Vec::new();
        for a in Accel::on_gpu() {
            if !out.iter().any(|b| same_walk(*b, a)) {
                out.push(a);
            }
        }
        out
    }

    /// The accel written with the old keys `accel` (its old names) and `traversal.layout`,
    /// for the error that says the new spelling.
    pub fn from_old_layout(accel: &str, layout: &str) -> Option<Accel> {
        let a = Accel::parse(accel).unwrap_or_default();
        match layout.trim().to_ascii_lowercase().as_str() {
            "stack" | "bvh2" => Some(a),
            "stackless" | "escape" | "threaded" => match a {
                Accel::Bvh2 | Accel::Bvh2Stackless => Some(Accel::Bvh2Stackless),
                Accel::Bvh2Hq | Accel::Bvh2HqStackless => Some(Accel::Bvh2HqStackless),
                _ => None,
            },
            "cwbvh" => Some(Accel::Cwbvh),
            "kdtree" => match a {
                Accel::KdtreeClip => Some(Accel::KdtreeClip),
                _ => Some(Accel::Kdtree),
            },
            _ => None,
        }
    }
}

fn same_walk(a: Accel, b: Accel) -> bool {
    match (a.entry().gpu, b.entry().gpu) {
        (Some(x), Some(y)) => x.module == y.module,
        _ => false,
    }
}

/// Every GPU walk, once each (the shader library holds them all).
pub fn walks() -> Vec<&'static GpuWalk> {
    Accel::one_per_walk()
        .into_iter()
        .filter_map(|a| a.entry().gpu)
        .collect()
}

/// A BVH2 near child first, a stack as deep as the tree (accel bounds the depth).
const STACK: GpuWalk = GpuWalk {
    module: "bvh2",
    wgsl: include_str!("bvh2.wgsl"),
    max_stack: rayflow_accel::MAX_DEPTH,
    tables: bvh2_stack_tables,
    instances: true,
};

/// A BVH2 depth first by escape indices ([`threaded`]), no stack.
const STACKLESS: GpuWalk = GpuWalk {
    module: "bvh2_stackless",
    wgsl: include_str!("bvh2_stackless.wgsl"),
    max_stack: 0,
    tables: bvh2_stackless_tables,
    instances: false,
};

/// obvhs' compressed wide BVH8 ([`cwbvh`]).
const CWBVH: GpuWalk = GpuWalk {
    module: "cwbvh",
    wgsl: include_str!("cwbvh.wgsl"),
    max_stack: cwbvh::CW_STACK,
    tables: cwbvh_tables,
    instances: false,
};

/// accel's SAH kd-tree ([`kdtree`]), a stack of two entries per level.
const KDTREE: GpuWalk = GpuWalk {
    module: "kdtree",
    wgsl: include_str!("kdtree.wgsl"),
    max_stack: kdtree::KD_MAX_STACK,
    tables: kdtree_tables,
    instances: false,
};

fn bvh2_of(res: &SceneResources) -> Result<&rayflow_accel::Bvh2, String> {
    res.accel.as_bvh2().ok_or_else(|| {
        format!(
            "the GPU BVH2 walks re-lay a BVH2; the scene's accel '{}' is none",
            res.accel.stats().backend
        )
    })
}

fn words(n: &[Bvh2Node]) -> &[[u32; 4]] {
    bytemuck::cast_slice::<Bvh2Node, [u32; 4]>(n)
}

fn bvh2_stack_tables(res: &SceneResources) -> Result<LayoutTables<'_>, String> {
    let bvh = bvh2_of(res)?;
    Ok(LayoutTables {
        node_words: Cow::Borrowed(words(bvh.nodes())),
        tris: Cow::Borrowed(bvh.tris()),
        scene_abs_max: bvh.scene_abs_max(),
        // A near-first walk pushes at most one far child per level.
        walk_stack: res.accel.stats().max_depth.max(1),
    })
}

fn bvh2_stackless_tables(res: &SceneResources) -> Result<LayoutTables<'_>, String> {
    let bvh = bvh2_of(res)?;
    Ok(LayoutTables {
        node_words: Cow::Owned(words(&threaded::thread_bvh2(bvh.nodes())?).to_vec()),
        tris: Cow::Borrowed(bvh.tris()),
        scene_abs_max: bvh.scene_abs_max(),
        walk_stack: 1,
    })
}

fn cwbvh_tables(res: &SceneResources) -> Result<LayoutTables<'_>, String> {
    let g = &res.scene.geometry;
    let cw = cwbvh::build_cwbvh(&g.positions, &g.triangles)?;
    Ok(LayoutTables {
        node_words: Cow::Owned(cw.node_words),
        tris: Cow::Owned(cw.tris),
        scene_abs_max: cw.scene_abs_max,
        walk_stack: cw.depth,
    })
}

fn kdtree_tables(res: &SceneResources) -> Result<LayoutTables<'_>, String> {
    let kd = res.accel.as_kdtree().ok_or_else(|| {
        format!(
            "the GPU kd-tree walk needs a kd-tree; the scene's accel '{}' is none",
            res.accel.stats().backend
        )
    })?;
    let t = kdtree::kdtree_tables(kd);
    Ok(LayoutTables {
        node_words: Cow::Owned(t.node_words),
        tris: Cow::Owned(t.tris),
        scene_abs_max: t.scene_abs_max,
        walk_stack: t.walk_stack,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_accel_has_an_entry_and_its_names_parse_back() {
        for &a in Accel::ALL {
            let _ = a.entry();
            assert_eq!(Accel::parse(a.name()), Some(a));
            assert_eq!(Accel::parse(&a.name().to_uppercase()), Some(a));
        }
        assert_eq!(Accel::parse("bvh2-fast"), Some(Accel::Bvh2));
        assert!(Accel::Brute
            .gpu_walk()
            .unwrap_err()
            .contains("bvh2-stackless"));
        let walks: Vec<&str> = walks().iter().map(|w| w.module).collect();
        assert_eq!(walks, ["bvh2", "bvh2_stackless", "cwbvh", "kdtree"]);
    }

    #[test]
    fn the_old_layout_key_maps_to_one_accel() {
        let old = |a: &str, l: &str| Accel::from_old_layout(a, l).map(Accel::name);
        assert_eq!(old("bvh2", "stackless"), Some("bvh2-stackless"));
        assert_eq!(old("bvh2-hq", "stackless"), Some("bvh2-hq-stackless"));
        assert_eq!(old("bvh2-hq", "stack"), Some("bvh2-hq"));
        assert_eq!(old("kdtree-clip", "kdtree"), Some("kdtree-clip"));
        assert_eq!(old("bvh2", "kdtree"), Some("kdtree"));
        assert_eq!(old("brute", "cwbvh"), Some("cwbvh"));
        assert_eq!(old("kdtree", "stackless"), None);
    }
}
