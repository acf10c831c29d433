//! The stage graph: validation errors name stage and slot; pruning follows the scene and
//! variant; DOT export has every stage.

use std::sync::Arc;

use rayflow::config::Variant;
use rayflow::integrators::build_graph;
use rayflow::kernels::SceneResources;
use rayflow::pipeline::{
    col, uses, BounceLoop, Capacity, CpuCtx, ElemType, GraphSpec, Need, PipelineError, SlotDecl,
    Stage,
};
use rayflow::scenes::{load_scene, SceneFeatures};

struct Fake {
    name: &'static str,
    reads: Vec<rayflow::pipeline::SlotUse>,
    writes: Vec<rayflow::pipeline::SlotUse>,
}

impl Stage<()> for Fake {
    fn name(&self) -> &'static str {
        self.name
    }
    fn reads(&self) -> Vec<rayflow::pipeline::SlotUse> {
        self.reads.clone()
    }
    fn writes(&self) -> Vec<rayflow::pipeline::SlotUse> {
        self.writes.clone()
    }
    fn needed(&self, _: &SceneFeatures) -> Need {
        Need::Yes
    }
    fn run_cpu(&self, _: &CpuCtx<'_, ()>) -> Result<(), PipelineError> {
        Ok(())
    }
}

fn spec(stages: Vec<Fake>, bounce: Option<BounceLoop>) -> GraphSpec<()> {
    GraphSpec {
        name: "test".into(),
        slots: vec![
            SlotDecl::stream("a", Capacity::PathPool, &[col("x", ElemType::F32)]),
            SlotDecl::stream("b", Capacity::PathPool, &[col("y", ElemType::U32)]),
        ],
        stages: stages
            .into_iter()
            .map(|s| Arc::new(s) as Arc<dyn Stage<()>>)
            .collect(),
        bounce,
        inputs: vec![],
    }
}

fn features() -> SceneFeatures {
    load_scene("cornell").unwrap().features()
}

fn err(spec: GraphSpec<()>) -> String {
    match spec.build(&features(), &[]) {
        Ok(_) => panic!("expected a validation error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn missing_writer_names_stage_and_slot() {
    let e = err(spec(
        vec![Fake {
            name: "reader",
            reads: vec![uses("a", "x", ElemType::F32)],
            writes: vec![],
        }],
        None,
    ));
    assert!(
        e.contains("reader") && e.contains("a.x") && e.contains("missing writer"),
        "{e}"
    );
}

#[test]
fn type_mismatch_names_stage_and_slot() {
    let e = err(spec(
        vec![
            Fake {
                name: "w",
                reads: vec![],
                writes: vec![uses("a", "x", ElemType::F32)],
            },
            Fake {
                name: "r",
                reads: vec![uses("a", "x", ElemType::U32)],
                writes: vec![],
            },
        ],
        None,
    ));
    assert!(
        e.contains("'r'") && e.contains("a.x") && e.contains("type mismatch"),
        "{e}"
    );
}

#[test]
fn cycle_outside_the_bounce_loop_is_an_error() {
    let stages = || {
        vec![
            Fake {
                name: "first",
                reads: vec![uses("b", "y", ElemType::U32)],
                writes: vec![uses("a", "x", ElemType::F32)],
            },
            Fake {
                name: "second",
                reads: vec![uses("a", "x", ElemType::F32)],
                writes: vec![uses("b", "y", ElemType::U32)],
            },
        ]
    };
    let e = err(spec(stages(), None));
    assert!(
        e.contains("first") && e.contains("b.y") && e.contains("cycle"),
        "{e}"
    );
    // The same feedback is fine when it is the declared bounce loop.
    let ok = spec(
        stages(),
        Some(BounceLoop {
            first: "first",
            last: "second",
            queue: "b",
        }),
    )
    .build(&features(), &[]);
    assert!(ok.is_ok(), "{:?}", ok.err());
}

#[test]
fn path_graph_keeps_all_stages_for_cornell() {
    let g = build_graph(&features(), &Variant::default()).unwrap();
    assert_eq!(
        g.stage_names(),
        vec![
            "raygen",
            "traverse",
            "intersect",
            "shadow",
            "shade",
            "material",
            "store"
        ]
    );
    assert!(g.bounce.is_some());
    let dot = g.to_dot();
    for s in [
        "raygen",
        "traverse",
        "intersect",
        "shadow",
        "shade",
        "material",
        "store",
    ] {
        assert!(dot.contains(&format!("\"{s}\"")), "{dot}");
    }
    assert!(
        dot.contains("style=dashed, color=red"),
        "the back edge must be drawn: {dot}"
    );
}

#[test]
fn direct_integrator_prunes_material_with_reason() {
    let v = Variant::default()
        .with_overrides(&["integrator=direct".into()])
        .unwrap();
    let g = build_graph(&features(), &v).unwrap();
    assert!(!g.is_kept("material"));
    assert!(g.bounce.is_none());
    let p = g.pruned.iter().find(|p| p.stage == "material").unwrap();
    assert!(p.reason.contains("direct"), "{}", p.reason);
    assert!(g.to_text().contains("pruned material"));
}

#[test]
fn scene_without_lights_prunes_shadow() {
    let mut scene = load_scene("cornell").unwrap();
    for m in &mut scene.materials {
        m.ke = glam::Vec3::ZERO;
    }
    let g = build_graph(&scene.features(), &Variant::default()).unwrap();
    assert!(!g.is_kept("shadow"));
    assert!(g
        .pruned
        .iter()
        .any(|p| p.stage == "shadow" && p.reason.contains("no emitters")));
}

#[test]
fn pinhole_and_thin_lens_raygen_follow_the_aperture() {
    let mut scene = load_scene("cornell").unwrap();
    let g = build_graph(&scene.features(), &Variant::default()).unwrap();
    assert!(g.to_text().contains("pinhole"));
    scene.camera.aperture = 5.0;
    let g = build_graph(&scene.features(), &Variant::default()).unwrap();
    assert!(g.to_text().contains("thin lens"));
}

#[test]
fn a_stage_touching_an_undeclared_column_is_stopped() {
    use rayflow::pipeline::{CpuExecutor, Sizes};
    struct Sneaky;
    impl Stage<()> for Sneaky {
        fn name(&self) -> &'static str {
            "sneaky"
        }
        fn reads(&self) -> Vec<rayflow::pipeline::SlotUse> {
            vec![]
        }
        fn writes(&self) -> Vec<rayflow::pipeline::SlotUse> {
            vec![uses("a", "x", ElemType::F32)]
        }
        fn needed(&self, _: &SceneFeatures) -> Need {
            Need::Yes
        }
        fn run_cpu(&self, ctx: &CpuCtx<'_, ()>) -> Result<(), PipelineError> {
            ctx.write::<u32>("b", "y").map(|_| ())
        }
    }
    let mut s = spec(vec![], None);
    s.stages = vec![Arc::new(Sneaky)];
    let g = s.build(&features(), &[]).unwrap();
    let mut ex = CpuExecutor::new(
        g,
        &Sizes {
            path_pool: 16,
            pixels: 16,
            per_path: vec![],
        },
    );
    let e = ex.run_batch(&()).unwrap_err().to_string();
    assert!(e.contains("sneaky") && e.contains("b.y"), "{e}");
}

#[allow(dead_code)]
fn _resources_type_is_the_kernels_one(_: &SceneResources) {}
