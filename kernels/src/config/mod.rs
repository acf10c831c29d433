//! The renderer's configuration, the variant: which integrator, backend, accel, traversal
//! scheme, sampler and settings a render uses. Read from TOML and `--set KEY=VALUE`;
//! unknown keys, wrong types, unknown names and out-of-range values are errors that name
//! the file (or `--set`), the key and what it accepts.
//!
//! It lives beside the stages it specialises and the registries its names select
//! ([`crate::accels`], [`crate::lookups`]), so a key that names one of them is typed by
//! the registry's own enum; the pipeline framework never sees it (a stage reads its keys
//! when the integrator builds it).

mod named;
mod settings;

use serde::{Deserialize, Serialize};

pub use crate::accels::Accel;
pub use named::{
    serde_named, unknown, Backend, ConvergenceCriterion, Integrator, LightSamplerKind, Named,
    SamplerKind, TraversalScheme,
};
pub use rayflow_gi::cache::LookupKind;
pub use rayflow_pipeline::WorkDistribution;
pub use settings::{
    AdaptiveSettings, CacheSettings, GraphSettings, LightSettings, PathSettings, PoolSettings,
    SamplerSettings, ShadowSettings, TextureSettings, TraversalSettings, CACHE_QUAD_PER_SCALE,
    CACHE_SCALE_ROWS,
};

/// A variant that cannot be used: where (`file:line:column`, or `--set`), the key, and why.
#[derive(thiserror::Error, Debug, Clone, PartialEq)]
#[error("{file}: {}{msg}", if key.is_empty() { String::new() } else { format!("key '{key}': ") })]
pub struct ConfigError {
    pub file: String,
    pub key: String,
    pub msg: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Variant {
    /// Where the variant came from (file name or "defaults"), for error messages.
    #[serde(skip)]
    pub source: String,
    pub integrator: Integrator,
    pub backend: Backend,
    /// The accel: its CPU structure and its GPU walk ([`crate::accels`]).
    pub accel: Accel,
    pub seed: u64,
    pub sampler: SamplerSettings,
    pub path: PathSettings,
    pub shadow: ShadowSettings,
    pub lights: LightSettings,
    pub pool: PoolSettings,
    pub traversal: TraversalSettings,
    pub graph: GraphSettings,
    pub cache: CacheSettings,
    pub adaptive: AdaptiveSettings,
    pub texture: TextureSettings,
    /// GPUs of a GPU render: a count, or `"all"` (every hardware GPU).
    pub gpus: GpuCount,
}

/// The variant's `gpus` key: how many devices a GPU render spreads over. Written as a
/// count (`2` or `"2"`, 1 to 64) or `"all"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpuCount {
    All,
    N(usize),
}

impl GpuCount {
    pub fn parse(s: &str) -> Option<GpuCount> {
        let t = s.trim();
        if t.eq_ignore_ascii_case("all") {
            return Some(GpuCount::All);
        }
        t.parse::<usize>()
            .ok()
            .filter(|&n| (1..=64).contains(&n))
            .map(GpuCount::N)
    }
}

impl Default for GpuCount {
    fn default() -> Self {
        GpuCount::N(1)
    }
}

impl std::fmt::Display for GpuCount {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GpuCount::All => f.write_str("all"),
            GpuCount::N(n) => write!(f, "{n}"),
        }
    }
}

impl Serialize for GpuCount {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for GpuCount {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Count(i64),
            Text(String),
        }
        let text = match Raw::deserialize(d) {
            Ok(Raw::Count(n)) => n.to_string(),
            Ok(Raw::Text(s)) => s,
            Err(_) => String::new(),
        };
        GpuCount::parse(&text).ok_or_else(|| {
            serde::de::Error::custom(format!("'{text}': expected a count in 1..=64 or \"all\""))
        })
    }
}

impl Default for Variant {
    fn default() -> Self {
        Variant {
            source: "defaults".into(),
            integrator: Integrator::Path,
            backend: Backend::Cpu,
            accel: Accel::Bvh2,
            seed: 0,
            sampler: SamplerSettings::default(),
            path: PathSettings::default(),
            shadow: ShadowSettings::default(),
            lights: LightSettings::default(),
            pool: PoolSettings::default(),
            traversal: TraversalSettings::default(),
            graph: GraphSettings::default(),
            cache: CacheSettings::default(),
            adaptive: AdaptiveSettings::default(),
            texture: TextureSettings::default(),
            gpus: GpuCount::N(1),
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

/// The dotted key of the TOML at byte `span`: the key before the `=` of a value's line,
/// or the key the span covers, under the last `[table]` header above it.
fn key_at(text: &str, span: std::ops::Range<usize>) -> String {
    let start = span.start.min(text.len());
    let line_start = text[..start].rfind('\n').map(|i| i + 1).unwrap_or(0);
    let line_end = text[start..]
        .find('\n')
        .map(|i| start + i)
        .unwrap_or(text.len());
    let line = &text[line_start..line_end];
    let key = match line.find('=') {
        Some(eq) if line_start + eq < start => line[..eq].trim(),
        _ => text[span.start.min(text.len())..span.end.min(text.len())].trim(),
    };
    let header = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('[') && !l.starts_with("[["))
        .and_then(|l| l.strip_prefix('['))
        .and_then(|l| l.split(']').next())
        .map(str::trim)
        .filter(|h| !h.is_empty() && !line.trim_start().starts_with('['));
    match header {
        Some(h) if !key.is_empty() => format!("{h}.{key}"),
        _ => key.to_string(),
    }
}

impl Variant {
    /// Parse a variant file's text; `source` names the file in errors.
    pub fn from_toml(text: &str, source: &str) -> Result<Variant, ConfigError> {
        let mut v: Variant = toml::from_str(text).map_err(|e| {
            let (file, key) = match e.span() {
                Some(sp) => {
                    let (l, c) = line_col(text, sp.start);
                    (format!("{source}:{l}:{c}"), key_at(text, sp))
                }
                None => (source.to_string(), String::new()),
            };
            ConfigError {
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
    pub fn load(path: &std::path::Path) -> Result<Variant, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.display().to_string(),
            key: String::new(),
            msg: format!("cannot read: {e}"),
        })?;
        Variant::from_toml(&text, &path.display().to_string())
    }

    /// Apply `KEY=VALUE` overrides by dotted path (`shadow.rays=4`). VALUE is read as a TOML
    /// value, or as a string when it is not one (`accel=bvh2`).
    pub fn with_overrides(&self, sets: &[String]) -> Result<Variant, ConfigError> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let set_err = |key: &str, msg: String| ConfigError {
            file: "--set".into(),
            key: key.to_string(),
            msg,
        };
        let mut table =
            toml::Table::try_from(self).map_err(|e| set_err("", format!("variant: {e}")))?;
        for s in sets {
            let (key, value) = s
                .split_once('=')
                .ok_or_else(|| set_err(s, "expected KEY=VALUE".into()))?;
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
                    t = e
                        .as_table_mut()
                        .ok_or_else(|| set_err(key, format!("'{p}' is not a table")))?;
                }
            }
            // Check each override on its own so the error names the key that is wrong.
            let trial: Result<Variant, _> = toml::Value::Table(table.clone()).try_into();
            if let Err(e) = trial {
                return Err(set_err(key, e.message().to_string()));
            }
        }
        let mut v: Variant = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| set_err("", e.message().to_string()))?;
        v.source = format!("{} + --set", self.source);
        v.check()?;
        Ok(v)
    }

    /// Range checks that serde cannot express.
    pub fn check(&self) -> Result<(), ConfigError> {
        let err = |key: &str, msg: String| {
            Err(ConfigError {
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
        if self.pool.gpu_paths > (1 << 26) {
            return err(
                "pool.gpu_paths",
                format!(
                    "{} is out of range 0..=67108864 (0: chosen by the render)",
                    self.pool.gpu_paths
                ),
            );
        }
        if !(1..=(1 << 20)).contains(&self.pool.gpu_mib) {
            return err(
                "pool.gpu_mib",
                format!("{} is out of range 1..=1048576", self.pool.gpu_mib),
            );
        }
        if !(1..=64).contains(&self.traversal.leaf_list) {
            return err(
                "traversal.leaf_list",
                format!("{} is out of range 1..=64", self.traversal.leaf_list),
            );
        }
        if let Some(old) = &self.traversal.layout {
            let old = old
                .as_str()
                .map(str::to_string)
                .unwrap_or_else(|| old.to_string());
            let new = match Accel::from_old_layout(self.accel.name(), &old) {
                Some(a) => format!("write accel = \"{a}\" instead"),
                None => format!("the accels are {}", Accel::list()),
            };
            return err(
                "traversal.layout",
                format!(
                    "the key is gone: `accel` names the GPU walk too ({new}; layout '{old}' with accel '{}')",
                    self.accel
                ),
            );
        }
        self.cache.check(&err)?;
        self.adaptive.check(&err)?;
        Ok(())
    }

    /// The `gpus` key.
    pub fn gpu_count(&self) -> GpuCount {
        self.gpus
    }

    /// An error about this variant's `key`.
    pub fn error(&self, key: &str, msg: impl Into<String>) -> ConfigError {
        ConfigError {
            file: self.source.clone(),
            key: key.into(),
            msg: msg.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gpu_pool_keys_default_set_and_check() {
        let d = Variant::default();
        assert_eq!((d.pool.gpu_paths, d.pool.gpu_mib), (0, 2048));
        let v = d
            .with_overrides(&["pool.gpu_paths=65536".into(), "pool.gpu_mib=4096".into()])
            .unwrap();
        assert_eq!((v.pool.gpu_paths, v.pool.gpu_mib), (65536, 4096));
        let v = Variant::from_toml("[pool]\ngpu_paths = 1\ngpu_mib = 1\n", "t.toml").unwrap();
        assert_eq!((v.pool.gpu_paths, v.pool.gpu_mib), (1, 1));
        for (set, key) in [
            ("pool.gpu_paths=67108865", "pool.gpu_paths"),
            ("pool.gpu_mib=0", "pool.gpu_mib"),
            ("pool.gpu_mib=1048577", "pool.gpu_mib"),
        ] {
            match d.with_overrides(&[set.into()]) {
                Err(ConfigError { key: k, .. }) => assert_eq!(k, key, "{set}"),
                other => panic!("{set}: {other:?}"),
            }
        }
    }

    #[test]
    fn a_wrong_name_gives_the_key_the_value_and_the_accepted_names() {
        let e =
            Variant::from_toml("seed = 1\n[cache]\nlookup = \"octre\"\n", "v.toml").unwrap_err();
        assert_eq!(e.file, "v.toml:3:10");
        assert_eq!(e.key, "cache.lookup");
        assert!(
            e.msg.contains("'octre'") && e.msg.contains("hashgrid"),
            "{e}"
        );
        let e = Variant::default()
            .with_overrides(&["integrator=hybird".into()])
            .unwrap_err();
        assert_eq!((e.file.as_str(), e.key.as_str()), ("--set", "integrator"));
        assert!(
            e.msg.contains("'hybird'") && e.msg.contains("direct+cache"),
            "{e}"
        );
        let e = Variant::from_toml("[path]\nmax_dept = 8\n", "v.toml").unwrap_err();
        assert_eq!(e.key, "path.max_dept", "{e}");
    }

    #[test]
    fn names_are_case_insensitive_and_written_back_canonically() {
        let v = Variant::default()
            .with_overrides(&[
                "backend=GPU".into(),
                "traversal.distribution=Persistent-Atomic".into(),
                "gpus=2".into(),
            ])
            .unwrap();
        assert_eq!(v.backend, Backend::Gpu);
        assert_eq!(v.traversal.distribution, WorkDistribution::PersistentAtomic);
        assert_eq!(v.gpus, GpuCount::N(2));
        let text = toml::to_string(&v).unwrap();
        assert!(text.contains("backend = \"gpu\""), "{text}");
        assert!(
            text.contains("distribution = \"persistent-atomic\""),
            "{text}"
        );
        assert_eq!(
            Variant::from_toml(&text, "back.toml").unwrap().gpus,
            GpuCount::N(2)
        );
        for bad in ["gpus=0", "gpus=65", "gpus=\"many\""] {
            let e = Variant::default()
                .with_overrides(&[bad.into()])
                .unwrap_err();
            assert_eq!(e.key, "gpus", "{bad}");
        }
    }
}
