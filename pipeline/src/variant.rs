//! Variant configuration: which integrator, backend, accel, traversal scheme, sampler and
//! settings a render uses. Read from TOML; unknown keys and out-of-range values are errors
//! that name the key and the file.

use serde::{Deserialize, Serialize};

use crate::PipelineError;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    #[default]
    Cpu,
    Gpu,
    Auto,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum TraversalScheme {
    /// The paper's uber-kernel: traversal and triangle tests in one kernel.
    #[default]
    Fused,
    /// traverse writes candidate leaves, intersect consumes them.
    Split,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum WorkDistribution {
    /// One thread per ray.
    #[default]
    Plain,
    /// Persistent threads, a static share of tiles per workgroup (the paper).
    PersistentStatic,
    /// Persistent threads fetching batches from an atomic counter (Aila & Laine).
    PersistentAtomic,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SamplerKind {
    /// Owen-scrambled Sobol (Burley 2020), per-pixel scramble.
    #[default]
    Sobol,
    /// Independent uniform random numbers from a counter-based hash.
    Independent,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PathSettings {
    /// Longest path, in bounces after the camera ray.
    pub max_depth: u32,
    /// Russian roulette on or off.
    pub rr: bool,
    /// First bounce at which roulette may end a path.
    pub rr_start_depth: u32,
}

impl Default for PathSettings {
    fn default() -> Self {
        PathSettings {
            max_depth: 1024,
            rr: true,
            rr_start_depth: 3,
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
pub struct PoolSettings {
    /// Paths in flight: bounds the executor's memory, whatever the image size.
    pub paths: usize,
}

impl Default for PoolSettings {
    fn default() -> Self {
        PoolSettings { paths: 1 << 17 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TraversalSettings {
    pub scheme: TraversalScheme,
    pub distribution: WorkDistribution,
    /// Candidate leaves per ray per traverse pass in the split scheme.
    pub leaf_list: u32,
}

impl Default for TraversalSettings {
    fn default() -> Self {
        TraversalSettings {
            scheme: TraversalScheme::Fused,
            distribution: WorkDistribution::Plain,
            leaf_list: 8,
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

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Variant {
    /// Where the variant came from (file name or "defaults"), for error messages.
    #[serde(skip)]
    pub source: String,
    /// `path`, `direct` (later issues add more).
    pub integrator: String,
    pub backend: Backend,
    /// Acceleration structure backend, by name (`bvh2`, `bvh2-hq`, ...).
    pub accel: String,
    pub seed: u64,
    pub sampler: SamplerSettings,
    pub path: PathSettings,
    pub shadow: ShadowSettings,
    pub pool: PoolSettings,
    pub traversal: TraversalSettings,
    pub graph: GraphSettings,
}

impl Default for Variant {
    fn default() -> Self {
        Variant {
            source: "defaults".into(),
            integrator: "path".into(),
            backend: Backend::Cpu,
            accel: "bvh2".into(),
            seed: 0,
            sampler: SamplerSettings::default(),
            path: PathSettings::default(),
            shadow: ShadowSettings::default(),
            pool: PoolSettings::default(),
            traversal: TraversalSettings::default(),
            graph: GraphSettings::default(),
        }
    }
}

/// Line and column (1-based) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
    (line, col)
}

impl Variant {
    /// Parse a variant file's text; `source` names the file in errors.
    pub fn from_toml(text: &str, source: &str) -> Result<Variant, PipelineError> {
        let mut v: Variant = toml::from_str(text).map_err(|e| {
            let (file, key) = match e.span() {
                Some(sp) => {
                    let (l, c) = line_col(text, sp.start);
                    (
                        format!("{source}:{l}:{c}"),
                        text[sp.clone()].trim().to_string(),
                    )
                }
                None => (source.to_string(), String::new()),
            };
            PipelineError::Variant {
                file,
                key,
                msg: e.message().to_string(),
            }
        })?;
        v.source = source.to_string();
        v.check()?;
        Ok(v)
    }

    /// Read a variant file.
    pub fn load(path: &std::path::Path) -> Result<Variant, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|e| PipelineError::Variant {
            file: path.display().to_string(),
            key: String::new(),
            msg: format!("cannot read: {e}"),
        })?;
        Variant::from_toml(&text, &path.display().to_string())
    }

    /// Apply `KEY=VALUE` overrides by dotted path (`shadow.rays=4`). VALUE is read as a TOML
    /// value, or as a string when it is not one (`accel=bvh2`).
    pub fn with_overrides(&self, sets: &[String]) -> Result<Variant, PipelineError> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let mut table = toml::Table::try_from(self)
            .map_err(|e| PipelineError::Graph(format!("variant: {e}")))?;
        for s in sets {
            let (key, value) = s.split_once('=').ok_or_else(|| PipelineError::Variant {
                file: "--set".into(),
                key: s.clone(),
                msg: "expected KEY=VALUE".into(),
            })?;
            let key = key.trim();
            let value = value.trim();
            let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("x = {value}"))
                .ok()
                .and_then(|mut t| t.remove("x"))
                .unwrap_or_else(|| toml::Value::String(value.to_string()));
            let parts: Vec<&str> = key.split('.').collect();
            let mut t = &mut table;
            for (i, p) in parts.iter().enumerate() {
                if i + 1 == parts.len() {
                    t.insert(p.to_string(), parsed.clone());
                } else {
                    let e = t
                        .entry(p.to_string())
                        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                    t = e.as_table_mut().ok_or_else(|| PipelineError::Variant {
                        file: "--set".into(),
                        key: key.to_string(),
                        msg: format!("'{p}' is not a table"),
                    })?;
                }
            }
            // Check each override on its own so the error names the key that is wrong.
            let trial: Result<Variant, _> = toml::Value::Table(table.clone()).try_into();
            if let Err(e) = trial {
                return Err(PipelineError::Variant {
                    file: "--set".into(),
                    key: key.to_string(),
                    msg: e.message().to_string(),
                });
            }
        }
        let mut v: Variant =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| PipelineError::Variant {
                    file: "--set".into(),
                    key: String::new(),
                    msg: e.message().to_string(),
                })?;
        v.source = format!("{} + --set", self.source);
        v.check()?;
        Ok(v)
    }

    /// Range checks that serde cannot express.
    pub fn check(&self) -> Result<(), PipelineError> {
        let err = |key: &str, msg: String| {
            Err(PipelineError::Variant {
                file: self.source.clone(),
                key: key.into(),
                msg,
            })
        };
        if !(1..=64).contains(&self.shadow.rays) {
            return err(
                "shadow.rays",
                format!("{} is out of range 1..=64", self.shadow.rays),
            );
        }
        if self.path.max_depth == 0 || self.path.max_depth > 4096 {
            return err(
                "path.max_depth",
                format!("{} is out of range 1..=4096", self.path.max_depth),
            );
        }
        if self.pool.paths < 64 || self.pool.paths > (1 << 26) {
            return err(
                "pool.paths",
                format!("{} is out of range 64..=67108864", self.pool.paths),
            );
        }
        if !(1..=64).contains(&self.traversal.leaf_list) {
            return err(
                "traversal.leaf_list",
                format!("{} is out of range 1..=64", self.traversal.leaf_list),
            );
        }
        Ok(())
    }

    /// Check a name-valued key against the names the caller knows (integrators, accels).
    pub fn check_name(&self, key: &str, value: &str, known: &[&str]) -> Result<(), PipelineError> {
        if known.contains(&value) {
            Ok(())
        } else {
            Err(PipelineError::Variant {
                file: self.source.clone(),
                key: key.into(),
                msg: format!("unknown value '{value}' (known: {})", known.join(", ")),
            })
        }
    }
}
