//! The CPU executor: runs a validated graph wavefront-style over a path pool. Each stage
//! runs over all live paths (kernels parallelise with rayon); the bounce loop repeats while
//! its queue is non-empty. Memory is the pool's, set by `Sizes`, not the image's.

use std::time::{Duration, Instant};

use crate::graph::StageGraph;
use crate::slot::Sizes;
use crate::store::{CpuCtx, SlotStore};
use crate::PipelineError;

/// Wall time spent in each stage, summed over batches and bounces.
#[derive(Clone, Debug, Default)]
pub struct StageTimings {
    pub stages: Vec<(&'static str, Duration, u64)>,
}

impl StageTimings {
    fn add(&mut self, name: &'static str, d: Duration) {
        match self.stages.iter_mut().find(|(n, _, _)| *n == name) {
            Some(e) => {
                e.1 += d;
                e.2 += 1;
            }
            None => self.stages.push((name, d, 1)),
        }
    }

    pub fn total(&self) -> Duration {
        self.stages.iter().map(|s| s.1).sum()
    }

    pub fn merge(&mut self, other: &StageTimings) {
        for (n, d, c) in &other.stages {
            match self.stages.iter_mut().find(|(m, _, _)| m == n) {
                Some(e) => {
                    e.1 += *d;
                    e.2 += *c;
                }
                None => self.stages.push((n, *d, *c)),
            }
        }
    }
}

/// Longest the bounce loop may run before the executor calls it a runaway.
const MAX_LOOP_ITERATIONS: usize = 1 << 16;

pub struct CpuExecutor<R> {
    pub graph: StageGraph<R>,
    pub store: SlotStore,
    pub timings: StageTimings,
    /// Paths in the loop queue at the start of each bounce, summed over batches: the decay
    /// of the live count (how much of a pass is the roulette tail).
    pub live_per_bounce: Vec<u64>,
    reads: Vec<Vec<crate::slot::SlotUse>>,
    writes: Vec<Vec<crate::slot::SlotUse>>,
}

impl<R> CpuExecutor<R> {
    pub fn new(graph: StageGraph<R>, sizes: &Sizes) -> Self {
        let store = SlotStore::new(&graph.slots, sizes);
        let n = graph.order.len();
        let reads = (0..n).map(|i| graph.stage(i).reads()).collect();
        let writes = (0..n).map(|i| graph.stage(i).writes()).collect();
        CpuExecutor {
            graph,
            store,
            timings: StageTimings::default(),
            live_per_bounce: Vec::new(),
            reads,
            writes,
        }
    }

    fn run_stage(&mut self, i: usize, res: &R) -> Result<(), PipelineError> {
        let stage = self.graph.stage(i).clone();
        let ctx = CpuCtx {
            store: &self.store,
            res,
            stage: stage.name(),
            reads: &self.reads[i],
            writes: &self.writes[i],
        };
        let t0 = Instant::now();
        stage.run_cpu(&ctx)?;
        self.timings.add(stage.name(), t0.elapsed());
        Ok(())
    }

    /// One batch: the stages before the loop, the loop until its queue empties, the rest.
    pub fn run_batch(&mut self, res: &R) -> Result<(), PipelineError> {
        let n = self.graph.order.len();
        let Some((first, last, queue)) = self.graph.bounce else {
            for i in 0..n {
                self.run_stage(i, res)?;
            }
            return Ok(());
        };
        for i in 0..first {
            self.run_stage(i, res)?;
        }
        let mut iterations = 0;
        while self.store.queue_len(queue) > 0 {
            if self.live_per_bounce.len() <= iterations {
                self.live_per_bounce.push(0);
            }
            self.live_per_bounce[iterations] += self.store.queue_len(queue) as u64;
            for i in first..=last {
                self.run_stage(i, res)?;
            }
            iterations += 1;
            if iterations > MAX_LOOP_ITERATIONS {
                return Err(PipelineError::Graph(format!(
                    "bounce loop ran {MAX_LOOP_ITERATIONS} times: queue '{queue}' never empties"
                )));
            }
        }
        for i in last + 1..n {
            self.run_stage(i, res)?;
        }
        Ok(())
    }
}
