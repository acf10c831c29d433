//! The stage graph: stages in petgraph with slots on the edges, validated and pruned
//! before anything runs.
//!
//! A graph is declared as an ordered list of stages plus (optionally) the bounce loop, the
//! one cycle allowed: the loop's stages run repeatedly while its queue is non-empty and may
//! read columns written later in the loop (carried round the back edge).

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::sync::Arc;

use petgraph::graph::{DiGraph, NodeIndex};
use rayflow_scenes::SceneFeatures;

use crate::slot::{SlotDecl, SlotUse};
use crate::stage::{Need, Stage};
use crate::PipelineError;

/// The bounce loop: stages `first..=last` (by name) repeat while `queue` holds items.
#[derive(Clone, Debug)]
pub struct BounceLoop {
    pub first: &'static str,
    pub last: &'static str,
    pub queue: &'static str,
}

/// What an integrator declares: slots, stages in order, the bounce loop, and the slots the
/// driver fills before a batch (work items, the film it accumulates into).
pub struct GraphSpec<R> {
    pub name: String,
    pub slots: Vec<SlotDecl>,
    pub stages: Vec<Arc<dyn Stage<R>>>,
    pub bounce: Option<BounceLoop>,
    pub inputs: Vec<&'static str>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pruned {
    pub stage: &'static str,
    pub reason: String,
}

/// An edge of the graph: the slot columns that flow from writer to reader.
#[derive(Clone, Debug)]
pub struct Flow {
    pub columns: Vec<SlotUse>,
    pub back_edge: bool,
}

/// A validated, pruned graph, ready for an executor.
pub struct StageGraph<R> {
    pub name: String,
    pub slots: Vec<SlotDecl>,
    pub graph: DiGraph<Arc<dyn Stage<R>>, Flow>,
    /// Kept stages in execution order (indices into `graph`).
    pub order: Vec<NodeIndex>,
    /// Range of `order` that forms the bounce loop, with its queue; None when no stage loops.
    pub bounce: Option<(usize, usize, &'static str)>,
    pub pruned: Vec<Pruned>,
    pub inputs: Vec<&'static str>,
}

impl<R> GraphSpec<R> {
    /// Remove the stages named in `remove` (the caller's choice, e.g. a setting), prune the
    /// ones the scene does not need, then validate what is left.
    pub fn build(
        self,
        features: &SceneFeatures,
        remove: &[String],
    ) -> Result<StageGraph<R>, PipelineError> {
        let names: BTreeSet<&str> = self.stages.iter().map(|s| s.name()).collect();
        for r in remove {
            if !names.contains(r.as_str()) {
                return Err(PipelineError::UnknownStage {
                    stage: r.clone(),
                    known: names.iter().map(|n| n.to_string()).collect(),
                });
            }
        }
        let mut kept: Vec<(usize, Arc<dyn Stage<R>>)> = Vec::new();
        let mut pruned = Vec::new();
        for (i, s) in self.stages.iter().enumerate() {
            if remove.iter().any(|r| r == s.name()) {
                pruned.push(Pruned {
                    stage: s.name(),
                    reason: "removed as asked, before validation".into(),
                });
                continue;
            }
            match s.needed(features) {
                Need::Yes => kept.push((i, s.clone())),
                Need::No(reason) => pruned.push(Pruned {
                    stage: s.name(),
                    reason,
                }),
            }
        }
        let pos = |name: &str| self.stages.iter().position(|s| s.name() == name);
        let loop_range = match &self.bounce {
            Some(b) => {
                let f = pos(b.first).ok_or_else(|| {
                    PipelineError::Graph(format!(
                        "bounce loop starts at unknown stage '{}'",
                        b.first
                    ))
                })?;
                let l = pos(b.last).ok_or_else(|| {
                    PipelineError::Graph(format!("bounce loop ends at unknown stage '{}'", b.last))
                })?;
                let last_kept = kept.iter().any(|(i, _)| *i == l);
                if f > l {
                    return Err(PipelineError::Graph(format!(
                        "bounce loop {} -> {} runs backwards",
                        b.last, b.first
                    )));
                }
                if last_kept {
                    Some((f, l, b.queue))
                } else {
                    None
                }
            }
            None => None,
        };
        let in_loop = |i: usize| {
            loop_range
                .map(|(f, l, _)| i >= f && i <= l)
                .unwrap_or(false)
        };

        // Type and existence checks for every declared use.
        let slot_decl = |u: &SlotUse, stage: &str, what: &str| -> Result<(), PipelineError> {
            let d = self
                .slots
                .iter()
                .find(|d| d.name == u.slot)
                .ok_or_else(|| PipelineError::Validation {
                    stage: stage.to_string(),
                    slot: u.to_string(),
                    msg: format!("{what} an undeclared slot"),
                })?;
            let c = d
                .column(u.column)
                .ok_or_else(|| PipelineError::Validation {
                    stage: stage.to_string(),
                    slot: u.to_string(),
                    msg: format!("{what} a column that slot '{}' does not declare", d.name),
                })?;
            if c.ty != u.ty {
                return Err(PipelineError::Validation {
                    stage: stage.to_string(),
                    slot: u.to_string(),
                    msg: format!(
                        "type mismatch: {what} it as {} but the slot declares {}",
                        u.ty.wgsl(),
                        c.ty.wgsl()
                    ),
                });
            }
            Ok(())
        };

        let mut graph: DiGraph<Arc<dyn Stage<R>>, Flow> = DiGraph::new();
        let nodes: Vec<NodeIndex> = kept
            .iter()
            .map(|(_, s)| graph.add_node(s.clone()))
            .collect();
        let writes: Vec<Vec<SlotUse>> = kept.iter().map(|(_, s)| s.writes()).collect();
        let mut edges: BTreeMap<(usize, usize, bool), Vec<SlotUse>> = BTreeMap::new();
        for (k, (i, s)) in kept.iter().enumerate() {
            for w in &writes[k] {
                slot_decl(w, s.name(), "writes")?;
            }
            for r in s.reads() {
                slot_decl(&r, s.name(), "reads")?;
                if self.inputs.contains(&r.slot) {
                    continue;
                }
                let writes_col = |j: usize| {
                    writes[j]
                        .iter()
                        .any(|w| w.slot == r.slot && w.column == r.column)
                };
                // Carried round the bounce loop from a later stage of the loop (the back edge);
                // the first iteration reads what was written before the loop.
                let carried = if in_loop(*i) {
                    (k + 1..kept.len())
                        .rev()
                        .find(|&j| in_loop(kept[j].0) && writes_col(j))
                } else {
                    None
                };
                if let Some(j) = carried {
                    edges.entry((j, k, true)).or_default().push(r);
                }
                // Nearest upstream writer.
                if let Some(j) = (0..k).rev().find(|&j| writes_col(j)) {
                    edges.entry((j, k, false)).or_default().push(r);
                    continue;
                }
                if carried.is_some() {
                    continue;
                }
                if let Some(j) = (k + 1..kept.len()).find(|&j| writes_col(j)) {
                    return Err(PipelineError::Validation {
                        stage: s.name().to_string(),
                        slot: r.to_string(),
                        msg: format!(
                            "cycle: it is written only by the later stage '{}', and only the bounce loop may feed back",
                            kept[j].1.name()
                        ),
                    });
                }
                return Err(PipelineError::Validation {
                    stage: s.name().to_string(),
                    slot: r.to_string(),
                    msg: "missing writer: no stage before it writes this column".into(),
                });
            }
        }
        for ((a, b, back), cols) in edges {
            graph.add_edge(
                nodes[a],
                nodes[b],
                Flow {
                    columns: cols,
                    back_edge: back,
                },
            );
        }
        // The forward graph must be acyclic; its topological order is the dispatch order.
        let forward = graph.filter_map(
            |_, n| Some(n.clone()),
            |_, e| if e.back_edge { None } else { Some(e.clone()) },
        );
        let topo = petgraph::algo::toposort(&forward, None).map_err(|c| {
            PipelineError::Graph(format!(
                "cycle through stage '{}' outside the bounce loop",
                forward[c.node_id()].name()
            ))
        })?;
        // Stable order: declared order, which the edges respect by construction; toposort is
        // the check, the declared order keeps loop stages contiguous.
        debug_assert_eq!(topo.len(), nodes.len());
        let order = nodes.clone();
        let bounce = loop_range.and_then(|(f, l, q)| {
            let first = kept.iter().position(|(i, _)| *i >= f)?;
            let last = kept.iter().rposition(|(i, _)| *i <= l)?;
            Some((first, last, q))
        });
        Ok(StageGraph {
            name: self.name,
            slots: self.slots,
            graph,
            order,
            bounce,
            pruned,
            inputs: self.inputs,
        })
    }
}

impl<R> StageGraph<R> {
    pub fn stage(&self, i: usize) -> &Arc<dyn Stage<R>> {
        &self.graph[self.order[i]]
    }

    pub fn stage_names(&self) -> Vec<&'static str> {
        self.order.iter().map(|n| self.graph[*n].name()).collect()
    }

    pub fn is_kept(&self, name: &str) -> bool {
        self.stage_names().contains(&name)
    }

    /// Human-readable listing: stages in order with what they read and write, the loop,
    /// and each pruned stage with the reason it went.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "graph {}", self.name);
        for (i, n) in self.order.iter().enumerate() {
            let st = &self.graph[*n];
            let mark = match self.bounce {
                Some((f, l, _)) if i >= f && i <= l => "  [loop]",
                _ => "",
            };
            let desc = st.describe();
            let _ = writeln!(
                s,
                "  {:>2}. {:<13} {}{}",
                i + 1,
                st.name(),
                if desc.is_empty() {
                    String::new()
                } else {
                    format!("({desc})")
                },
                mark
            );
            let r: BTreeSet<&str> = st.reads().iter().map(|u| u.slot).collect();
            let w: BTreeSet<&str> = st.writes().iter().map(|u| u.slot).collect();
            let _ = writeln!(
                s,
                "      reads {}  writes {}",
                r.into_iter().collect::<Vec<_>>().join(","),
                w.into_iter().collect::<Vec<_>>().join(",")
            );
        }
        match self.bounce {
            Some((f, l, q)) => {
                let _ = writeln!(
                    s,
                    "  bounce loop: {} -> {} while queue '{}' is non-empty",
                    self.stage(l).name(),
                    self.stage(f).name(),
                    q
                );
            }
            None => {
                let _ = writeln!(s, "  no bounce loop: each path ends after one pass");
            }
        }
        if self.pruned.is_empty() {
            let _ = writeln!(s, "  pruned: none");
        }
        for p in &self.pruned {
            let _ = writeln!(s, "  pruned {:<13} {}", p.stage, p.reason);
        }
        s
    }

    /// Graphviz DOT: kept stages as boxes, edges labelled with slots, the back edge dashed,
    /// pruned stages greyed with their reason.
    pub fn to_dot(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "digraph \"{}\" {{", self.name);
        let _ = writeln!(s, "  rankdir=LR; node [shape=box, fontname=\"Helvetica\"];");
        for n in self.graph.node_indices() {
            let st = &self.graph[n];
            let desc = st.describe();
            let _ = writeln!(
                s,
                "  \"{}\" [label=\"{}{}\"];",
                st.name(),
                st.name(),
                if desc.is_empty() {
                    String::new()
                } else {
                    format!("\\n{}", desc.replace('"', "'"))
                }
            );
        }
        for e in self.graph.edge_indices() {
            let (a, b) = self.graph.edge_endpoints(e).expect("edge");
            let f = &self.graph[e];
            let slots: BTreeSet<&str> = f.columns.iter().map(|c| c.slot).collect();
            let label = slots.into_iter().collect::<Vec<_>>().join(",");
            let style = if f.back_edge {
                ", style=dashed, color=red, constraint=false"
            } else {
                ""
            };
            let _ = writeln!(
                s,
                "  \"{}\" -> \"{}\" [label=\"{}\"{}];",
                self.graph[a].name(),
                self.graph[b].name(),
                label,
                style
            );
        }
        for p in &self.pruned {
            let _ = writeln!(
                s,
                "  \"{}\" [style=dashed, color=gray, fontcolor=gray, label=\"{}\\npruned: {}\"];",
                p.stage,
                p.stage,
                p.reason.replace('"', "'")
            );
        }
        let _ = writeln!(s, "}}");
        s
    }
}
