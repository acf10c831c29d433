//! The benchmark suite file (TOML) and its expansion into a plan of runs.
//!
//! ```toml
//! [suite]
//! name = "smoke"
//! backend = "cpu"            # applied to every variant before its own overrides
//! repetitions = 2            # each repetition uses seed = variant seed + repetition
//! baseline = "path"          # the variant speed-ups are measured against
//! metric = "rel_mse"         # rel_mse | rmse | smape | flip: the summary's error
//! skip_invalid = false       # true: a run whose variant is unknown is skipped, not fatal
//! # warmup = 1               # untimed renders of each run's variant before it (default 0)
//! # error_levels = [1e-2, 1e-3]   # default: the baseline's errors at its budgets
//! # reference_dir = "refs"        # default: OUT/references (relative to the suite file)
//!
//! [base]                     # the variant every entry starts from
//! # file = "variant.toml"    # relative to the suite file
//! set = ["path.max_depth=16"]
//!
//! [[scene]]
//! name = "cornell"           # built-in name, or a path relative to the suite file
//! size = [64, 64]
//! reference_spp = 1024
//!
//! [[variant]]
//! name = "path"
//! [[variant]]
//! name = "direct"
//! set = ["integrator=direct"]
//! matrix = { "shadow.rays" = [1, 4] }   # this entry × the product of these values
//!
//! [matrix]                   # applied to every entry (cartesian product)
//! accel = ["bvh2", "bvh2-hq"]
//!
//! [budgets]
//! spp = [1, 4, 16]
//! seconds = [0.1]
//! ```
//!
//! Overrides are any dotted variant key (`cache.lookup=octree`), applied with
//! [`Variant::with_overrides`], so keys added to the variant later need no change here.
//! Errors in the file name `file:line:column` and the key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use rayflow_kernels::config::Variant;
use serde::Deserialize;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    suite: Header,
    #[serde(default)]
    base: BaseEntry,
    #[serde(default)]
    scene: Vec<SceneEntry>,
    #[serde(default)]
    variant: Vec<VariantEntry>,
    #[serde(default)]
    matrix: BTreeMap<String, Spanned<Vec<toml::Value>>>,
    budgets: Spanned<BudgetsEntry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    name: String,
    #[serde(default)]
    backend: Option<String>,
    #[serde(default = "one")]
    repetitions: Spanned<u32>,
    #[serde(default)]
    baseline: Option<Spanned<String>>,
    #[serde(default)]
    metric: Option<Spanned<String>>,
    #[serde(default)]
    skip_invalid: bool,
    #[serde(default)]
    error_levels: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    reference_dir: Option<String>,
    #[serde(default)]
    warmup: Option<u32>,
}

fn one() -> Spanned<u32> {
    Spanned::new(0..0, 1)
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct BaseEntry {
    #[serde(default)]
    file: Option<Spanned<String>>,
    #[serde(default)]
    set: Vec<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneEntry {
    name: Spanned<String>,
    #[serde(default)]
    label: Option<String>,
    #[serde(default)]
    size: Option<Spanned<Vec<u32>>>,
    #[serde(default)]
    reference: Option<String>,
    #[serde(default)]
    reference_spp: Option<Spanned<u32>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VariantEntry {
    name: Spanned<String>,
    #[serde(default)]
    set: Vec<Spanned<String>>,
    #[serde(default)]
    matrix: BTreeMap<String, Spanned<Vec<toml::Value>>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct BudgetsEntry {
    #[serde(default)]
    spp: Vec<u32>,
    #[serde(default)]
    seconds: Vec<f64>,
}

/// A budget level of the suite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BudgetLevel {
    Spp(u32),
    Seconds(f64),
}

impl BudgetLevel {
    /// `16spp` or `0.5s`, for names and tables.
    pub fn label(&self) -> String {
        match self {
            BudgetLevel::Spp(n) => format!("{n}spp"),
            BudgetLevel::Seconds(s) => format!("{s}s"),
        }
    }
    pub fn kind(&self) -> &'static str {
        match self {
            BudgetLevel::Spp(_) => "spp",
            BudgetLevel::Seconds(_) => "seconds",
        }
    }
    pub fn value(&self) -> f64 {
        match self {
            BudgetLevel::Spp(n) => *n as f64,
            BudgetLevel::Seconds(s) => *s,
        }
    }
}

/// One scene of the suite.
#[derive(Clone, Debug)]
pub struct SuiteScene {
    /// The spec given to the scene loader (a relative path already resolved).
    pub spec: String,
    /// Short name for files and tables.
    pub label: String,
    pub size: Option<(u32, u32)>,
    /// Explicit reference EXR; `None` = the reference cache.
    pub reference: Option<PathBuf>,
    pub reference_spp: u32,
    /// `file:line` of the entry, for errors found later (a scene that does not load).
    pub at: String,
}

/// One variant of the expanded matrix: its name, the overrides in the order they apply and
/// where in the suite file each came from.
#[derive(Clone, Debug)]
pub struct SuiteVariant {
    pub name: String,
    pub sets: Vec<String>,
    pub set_origins: Vec<String>,
    /// `file:line` of the `[[variant]]` entry.
    pub at: String,
}

/// The suite, parsed and expanded (variants not yet resolved against the variant schema).
#[derive(Clone, Debug)]
pub struct Suite {
    pub name: String,
    pub file: PathBuf,
    pub base_file: Option<PathBuf>,
    pub repetitions: u32,
    pub baseline: String,
    pub metric: String,
    pub skip_invalid: bool,
    pub error_levels: Option<Vec<f64>>,
    pub reference_dir: Option<PathBuf>,
    /// Untimed renders before each run (None: none).
    pub warmup: Option<u32>,
    pub scenes: Vec<SuiteScene>,
    pub variants: Vec<SuiteVariant>,
    pub budgets: Vec<BudgetLevel>,
}

/// Error metrics the summary can rank by.
pub const METRICS: &[&str] = &["rel_mse", "rmse", "smape", "flip"];

struct Ctx<'a> {
    file: String,
    text: &'a str,
}

impl Ctx<'_> {
    fn at(&self, span: std::ops::Range<usize>) -> String {
        let before = &self.text[..span.start.min(self.text.len())];
        let line = before.matches('\n').count() + 1;
        let col = before.len() - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
        format!("{}:{line}:{col}", self.file)
    }
    fn err<T>(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        msg: impl std::fmt::Display,
    ) -> Result<T> {
        bail!("{}: key '{key}': {msg}", self.at(span))
    }
}

impl Suite {
    /// Reads and expands a suite file.
    pub fn load(path: &Path) -> Result<Suite> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("{}: cannot read the suite file: {e}", path.display()))?;
        Suite::parse(&text, path)
    }

    /// Parses suite text; `path` names the file in errors and anchors relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Suite> {
        let cx = Ctx {
            file: path.display().to_string(),
            text,
        };
        let f: SuiteFile = toml::from_str(text).map_err(|e| {
            let at = e
                .span()
                .map(|s| cx.at(s))
                .unwrap_or_else(|| cx.file.clone());
            let key = e
                .span()
                .and_then(|s| key_at(text, s.start))
                .map(|k| format!("key '{k}': "))
                .unwrap_or_default();
            anyhow::anyhow!("{at}: {key}{}", e.message().trim())
        })?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let resolve = |p: &str| -> PathBuf {
            let p = Path::new(p);
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                dir.join(p)
            }
        };

        let h = &f.suite;
        if *h.repetitions.get_ref() == 0 || *h.repetitions.get_ref() > 1000 {
            return cx.err(
                h.repetitions.span(),
                "suite.repetitions",
                "must be in 1..=1000",
            );
        }
        let metric = match &h.metric {
            Some(m) if !METRICS.contains(&m.get_ref().as_str()) => {
                return cx.err(
                    m.span(),
                    "suite.metric",
                    format!(
                        "unknown metric '{}' (known: {})",
                        m.get_ref(),
                        METRICS.join(", ")
                    ),
                )
            }
            Some(m) => m.get_ref().clone(),
            None => "rel_mse".into(),
        };
        if let Some(l) = &h.error_levels {
            if l.get_ref().iter().any(|x| !(x.is_finite() && *x > 0.0)) {
                return cx.err(l.span(), "suite.error_levels", "levels must be positive");
            }
        }

        let mut scenes = Vec::new();
        if f.scene.is_empty() {
            bail!("{}: the suite has no [[scene]] entry", cx.file);
        }
        for s in &f.scene {
            let name = s.name.get_ref();
            let spec = if rayflow_scenes::builtin(name).is_some() {
                name.clone()
            } else {
                resolve(name).display().to_string()
            };
            let size = match &s.size {
                None => None,
                Some(sz) => match sz.get_ref().as_slice() {
                    &[w, h] if (1..=16384).contains(&w) && (1..=16384).contains(&h) => Some((w, h)),
                    _ => {
                        return cx.err(
                            sz.span(),
                            "scene.size",
                            "expected [width, height], each 1..=16384",
                        )
                    }
                },
            };
            let reference_spp = match &s.reference_spp {
                Some(n) if *n.get_ref() == 0 => {
                    return cx.err(n.span(), "scene.reference_spp", "must be at least 1")
                }
                Some(n) => *n.get_ref(),
                None => 1024,
            };
            let label = s.label.clone().unwrap_or_else(|| {
                Path::new(name)
                    .file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_else(|| name.clone())
                    .replace(['/', ':', ' '], "_")
            });
            if scenes
                .iter()
                .any(|o: &SuiteScene| o.label == label && o.size == size)
            {
                return cx.err(
                    s.name.span(),
                    "scene.name",
                    format!("scene '{label}' is listed twice at the same size; give one a `label`"),
                );
            }
            scenes.push(SuiteScene {
                spec,
                label,
                size,
                reference: s.reference.as_deref().map(resolve),
                reference_spp,
                at: cx.at(s.name.span()),
            });
        }

        let budgets_span = f.budgets.span();
        let b = f.budgets.into_inner();
        let mut budgets: Vec<BudgetLevel> = Vec::new();
        for &n in &b.spp {
            if n == 0 {
                return cx.err(
                    budgets_span,
                    "budgets.spp",
                    "sample counts must be at least 1",
                );
            }
            budgets.push(BudgetLevel::Spp(n));
        }
        for &s in &b.seconds {
            if !(s.is_finite() && s > 0.0) {
                return cx.err(
                    budgets_span,
                    "budgets.seconds",
                    "time budgets must be positive",
                );
            }
            budgets.push(BudgetLevel::Seconds(s));
        }
        if budgets.is_empty() {
            return cx.err(
                budgets_span,
                "budgets",
                "name at least one level in `spp` or `seconds`",
            );
        }

        // Base overrides, then the suite backend, then the entry's, then its matrix cell.
        let mut base_sets: Vec<(String, String)> = Vec::new();
        if let Some(b) = &h.backend {
            base_sets.push((
                format!("backend={b}"),
                format!("{}: suite.backend", cx.file),
            ));
        }
        for s in &f.base.set {
            base_sets.push((s.get_ref().clone(), cx.at(s.span())));
        }
        let entries: Vec<VariantEntryView> = if f.variant.is_empty() {
            vec![VariantEntryView {
                name: "base".into(),
                sets: Vec::new(),
                matrix: Vec::new(),
                at: format!("{}: [base]", cx.file),
            }]
        } else {
            f.variant
                .iter()
                .map(|v| VariantEntryView {
                    name: v.name.get_ref().clone(),
                    sets: v
                        .set
                        .iter()
                        .map(|s| (s.get_ref().clone(), cx.at(s.span())))
                        .collect(),
                    matrix: matrix_axes(&cx, &v.matrix),
                    at: cx.at(v.name.span()),
                })
                .collect()
        };
        let global_axes = matrix_axes(&cx, &f.matrix);
        for axes in std::iter::once(&global_axes).chain(entries.iter().map(|e| &e.matrix)) {
            for a in axes {
                if a.values.is_empty() {
                    bail!(
                        "{}: key 'matrix.{}': the list of values is empty",
                        a.at,
                        a.key
                    );
                }
            }
        }
        let mut variants = Vec::new();
        for e in &entries {
            let axes: Vec<&Axis> = global_axes.iter().chain(e.matrix.iter()).collect();
            for cell in cartesian(&axes) {
                let mut name = e.name.clone();
                let mut sets: Vec<(String, String)> = base_sets.clone();
                sets.extend(e.sets.iter().cloned());
                let mut tags = Vec::new();
                for (axis, value) in axes.iter().zip(&cell) {
                    tags.push(format!("{}={}", axis.key, value_text(value)));
                    sets.push((
                        format!("{}={}", axis.key, override_value(value)),
                        axis.at.clone(),
                    ));
                }
                if !tags.is_empty() {
                    name = format!("{name} {}", tags.join(","));
                }
                if variants.iter().any(|v: &SuiteVariant| v.name == name) {
                    bail!(
                        "{}: key 'variant.name': two variants are named '{name}'",
                        e.at
                    );
                }
                variants.push(SuiteVariant {
                    name,
                    set_origins: sets.iter().map(|s| s.1.clone()).collect(),
                    sets: sets.into_iter().map(|s| s.0).collect(),
                    at: e.at.clone(),
                });
            }
        }
        let baseline = match &h.baseline {
            Some(b) => {
                if !variants.iter().any(|v| &v.name == b.get_ref()) {
                    return cx.err(
                        b.span(),
                        "suite.baseline",
                        format!(
                            "no variant is named '{}' (variants: {})",
                            b.get_ref(),
                            variants
                                .iter()
                                .map(|v| v.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    );
                }
                b.get_ref().clone()
            }
            None => variants
                .iter()
                .find(|v| v.name == "path")
                .unwrap_or(&variants[0])
                .name
                .clone(),
        };
        Ok(Suite {
            name: h.name.clone(),
            file: path.to_path_buf(),
            base_file: f.base.file.as_ref().map(|p| resolve(p.get_ref())),
            repetitions: *h.repetitions.get_ref(),
            baseline,
            metric,
            skip_invalid: h.skip_invalid,
            error_levels: h.error_levels.as_ref().map(|l| l.get_ref().clone()),
            reference_dir: h.reference_dir.as_deref().map(resolve),
            warmup: h.warmup,
            scenes,
            variants,
            budgets,
        })
    }

    /// The base variant: the `[base] file` or the defaults.
    pub fn base_variant(&self) -> Result<Variant> {
        Ok(match &self.base_file {
            Some(p) => Variant::load(p)?,
            None => Variant::default(),
        })
    }

    /// Runs the suite asks for: scenes × variants × budgets × repetitions.
    /// Keep only the scenes labelled `labels` (in the suite's order); a label the suite
    /// lacks is an error that lists the labels it has.
    pub fn keep_scenes(&mut self, labels: &[String]) -> anyhow::Result<()> {
        for l in labels {
            if !self.scenes.iter().any(|s| &s.label == l) {
                let have: Vec<&str> = self.scenes.iter().map(|s| s.label.as_str()).collect();
                anyhow::bail!(
                    "{}: --scenes: the suite has no scene '{l}' (its scenes: {})",
                    self.file.display(),
                    have.join(", ")
                );
            }
        }
        self.scenes.retain(|s| labels.contains(&s.label));
        Ok(())
    }

    pub fn run_count(&self) -> usize {
        self.scenes.len() * self.variants.len() * self.budgets.len() * self.repetitions as usize
    }
}

/// The dotted key of the `key = value` line holding byte `offset`, prefixed by the table
/// header above it (`suite.repetitions`); `None` when the line is not an assignment.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    let (k, _) = line.split_once('=')?;
    let k = k.trim().trim_matches('"');
    if k.is_empty() || k.starts_with('[') || k.contains(' ') {
        return None;
    }
    let header = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|h| h.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    Some(match header {
        Some(h) if !h.is_empty() => format!("{h}.{k}"),
        _ => k.to_string(),
    })
}

struct VariantEntryView {
    name: String,
    sets: Vec<(String, String)>,
    matrix: Vec<Axis>,
    at: String,
}

struct Axis {
    key: String,
    values: Vec<toml::Value>,
    at: String,
}

fn matrix_axes(cx: &Ctx, m: &BTreeMap<String, Spanned<Vec<toml::Value>>>) -> Vec<Axis> {
    m.iter()
        .map(|(k, v)| Axis {
            key: k.clone(),
            values: v.get_ref().clone(),
            at: cx.at(v.span()),
        })
        .collect()
}

/// Every combination of one value per axis (one empty combination for no axes).
fn cartesian<'a>(axes: &[&'a Axis]) -> Vec<Vec<&'a toml::Value>> {
    let mut out: Vec<Vec<&toml::Value>> = vec![Vec::new()];
    for a in axes {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                a.values.iter().map(move |v| {
                    let mut p = prefix.clone();
                    p.push(v);
                    p
                })
            })
            .collect();
    }
    out
}

/// A matrix value as an override's right-hand side (TOML syntax, strings quoted).
fn override_value(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("{s:?}"),
        other => other.to_string(),
    }
}

/// A matrix value for a variant's name (strings bare).
fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
[suite]
name = "t"
repetitions = 2

[[scene]]
name = "cornell"
size = [8, 8]

[[variant]]
name = "path"
[[variant]]
name = "direct"
set = ["integrator=direct"]
matrix = { "shadow.rays" = [1, 4] }

[matrix]
accel = ["bvh2", "bvh2-hq"]

[budgets]
spp = [1, 2]
"#;

    #[test]
    fn matrix_expands_as_a_cartesian_product() {
        let s = Suite::parse(OK, Path::new("t.toml")).unwrap();
        let names: Vec<&str> = s.variants.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "path accel=bvh2",
                "path accel=bvh2-hq",
                "direct accel=bvh2,shadow.rays=1",
                "direct accel=bvh2,shadow.rays=4",
                "direct accel=bvh2-hq,shadow.rays=1",
                "direct accel=bvh2-hq,shadow.rays=4",
            ]
        );
        assert_eq!(s.run_count(), 6 * 2 * 2);
        let d = &s.variants[3];
        assert_eq!(
            d.sets,
            ["integrator=direct", "accel=\"bvh2\"", "shadow.rays=4"]
        );
        assert_eq!(s.baseline, "path accel=bvh2");
    }

    #[test]
    fn errors_name_file_line_and_key() {
        let bad = OK.replace("repetitions = 2", "repetitions = 2\nrepetitionz = 3");
        let e = Suite::parse(&bad, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.toml:5:") && e.contains("repetitionz"), "{e}");
        let bad = OK.replace("repetitions = 2", "repetitions = \"two\"");
        let e = Suite::parse(&bad, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("s.toml:4:") && e.contains("key 'suite.repetitions'"),
            "{e}"
        );
        let bad = OK.replace("size = [8, 8]", "size = [8]");
        let e = Suite::parse(&bad, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.toml:8:") && e.contains("scene.size"), "{e}");
        let bad = OK.replace("spp = [1, 2]", "spp = []");
        let e = Suite::parse(&bad, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("budgets"), "{e}");
    }
}
