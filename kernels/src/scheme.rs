//! The traversal scheme as a transformation of a graph spec: it swaps stages of the fused
//! scheme for their split twins, so it sits above the stages rather than in one of them.

use std::sync::Arc;

use rayflow_pipeline::{GraphSpec, Stage};

use crate::config::{TraversalScheme, Variant};

use crate::intersect::IntersectSplit;
use crate::resources::SceneResources;
use crate::slots::split_declarations;
use crate::traverse::{Requeue, TraverseSplit};

/// Turn a path graph spec into the variant's traversal scheme: for `split`, traverse and
/// intersect become [`TraverseSplit`] and [`IntersectSplit`],
/// [`Requeue`] follows the bounce loop's last stage and ends the loop, and the split slots
/// are declared. A spec without a bounce loop or a traverse stage is left as it is.
pub fn apply_scheme(spec: &mut GraphSpec<SceneResources>, variant: &Variant) {
    if variant.traversal.scheme != TraversalScheme::Split {
        return;
    }
    let Some(bounce) = spec.bounce.as_mut() else {
        return;
    };
    let pos = |stages: &[Arc<dyn Stage<SceneResources>>], n: &str| {
        stages.iter().position(|s| s.name() == n)
    };
    let (Some(t), Some(i), Some(last)) = (
        pos(&spec.stages, "traverse"),
        pos(&spec.stages, "intersect"),
        pos(&spec.stages, bounce.last),
    ) else {
        return;
    };
    let k = variant.traversal.leaf_list;
    spec.stages[t] = Arc::new(TraverseSplit { leaf_list: k });
    spec.stages[i] = Arc::new(IntersectSplit { leaf_list: k });
    spec.stages.insert(last + 1, Arc::new(Requeue));
    bounce.last = "requeue";
    spec.slots.extend(split_declarations());
}
