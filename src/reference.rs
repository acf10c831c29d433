//! `rayflow reference`: a progressive, resumable reference image with the unbiased `path`
//! integrator on the CPU.
//!
//! A reference is three files: `ref.exr` (the mean image), `ref.film` (the raw f32 film sums:
//! sum, odd-sample sum, even-sample sum, count per pixel) and `ref.json` (the sidecar: what
//! was rendered, how many samples, the noise estimate). Rendering again into the same `--out`
//! with the same scene, camera, size, seed stream and path settings continues the sample
//! sequence from the film sums: sample index `k` of pixel `p` is the same number whether it was
//! taken in one run or in the second of two, and each pixel's samples are added in index order
//! onto the same f32 sums, so N + M samples equal one uninterrupted render of N + M samples
//! bit for bit (tests/reference_cmd.rs checks 8 + 8 against 16).
//!
//! Noise estimate: the odd- and even-indexed samples give two independent estimates `o`, `e`
//! of each pixel, each from half the samples. The variance of the full mean `(o + e)/2` is
//! estimated by `(o − e)²/4` per channel, so the sidecar's `rel_mse_estimate` is the mean over
//! pixels and channels of `(o − e)²/4 / (m² + 0.01)` (m = the full mean), the relMSE the
//! reference itself has against the converged image, and `rmse_estimate` = sqrt(mean (o−e)²/4).
//! How good it is (tests/reference_cmd.rs, Cornell 32×32, 64 spp against 1024 spp): with
//! independent samples the real error was 1.29× the estimate (the variance part is unbiased;
//! the denominator uses the noisy mean, so bright outliers hide a little of their error);
//! with the default Owen-scrambled Sobol sampler the full sequence is better stratified than
//! either half and the estimate is conservative: the real error was 0.42× the estimate.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, ensure, Context, Result};
use glam::Vec4;
use rayflow_kernels::config::{Backend, Integrator, Variant};
use rayflow_scenes::Scene;
use serde_json::{json, Value};

use crate::image_io::{self, RgbImage};
use crate::metrics::REL_MSE_EPS;
use crate::render::{render_resumed, Budget, Film, RenderOptions, Resume};

/// Seed of the reference sample stream by default: far from the small seeds bench runs use
/// (0, 1, 2, …), so a test image never shares samples with its reference.
pub const REFERENCE_SEED: u64 = 0x7265_6665_7265_6e63; // "referenc"

/// Sidecar `kind` of a reference.
pub const SIDECAR_KIND: &str = "rayflow-reference";

/// What to render a reference of.
#[derive(Clone, Debug)]
pub struct ReferenceSpec {
    /// The scene as given on the command line (built-in name or file).
    pub scene: String,
    /// Film size; `None` = the scene's.
    pub size: Option<(u32, u32)>,
    /// The variant: integrator `path`, backend `cpu`; its seed, sampler and path settings
    /// define the sample stream.
    pub variant: Variant,
}

impl ReferenceSpec {
    /// The default reference variant for a scene: unbiased path, CPU, [`REFERENCE_SEED`].
    pub fn new(scene: &str, size: Option<(u32, u32)>) -> Self {
        let mut variant = Variant {
            seed: REFERENCE_SEED,
            ..Variant::default()
        };
        variant.source = "reference".into();
        ReferenceSpec {
            scene: scene.to_string(),
            size,
            variant,
        }
    }
}

/// How many samples a call adds.
#[derive(Clone, Copy, Debug)]
pub enum AddSamples {
    /// Exactly this many passes more.
    Spp(u32),
    /// Whole passes until this many seconds have passed (at least one).
    Seconds(f64),
    /// As many passes as needed for at least this total (zero if already there).
    UpTo(u32),
}

/// A reference on disk after [`render_reference`]: the image and its sidecar.
#[derive(Clone, Debug)]
pub struct Reference {
    pub image: RgbImage,
    pub sidecar: Value,
    /// Total samples per pixel.
    pub spp: u32,
    /// Samples added by this call (0 when the file already had enough).
    pub added: u32,
    /// True when the call continued an existing reference.
    pub resumed: bool,
    pub exr: PathBuf,
}

/// The film file next to a reference EXR (`ref.exr` → `ref.film`).
pub fn film_path(exr: &Path) -> PathBuf {
    exr.with_extension("film")
}

/// Renders or extends the reference at `out` (EXR; the film and sidecar go next to it).
pub fn render_reference(
    spec: &ReferenceSpec,
    out: &Path,
    add: AddSamples,
    progress: bool,
) -> Result<Reference> {
    image_io::check_exr_path(out)?;
    let v = &spec.variant;
    ensure!(
        v.integrator == Integrator::Path,
        "{}: key 'integrator': a reference needs the unbiased 'path' integrator, not '{}'",
        v.source,
        v.integrator
    );
    ensure!(
        v.backend == Backend::Cpu,
        "{}: key 'backend': references render on the CPU (resumable film sums)",
        v.source
    );
    let scene = Arc::new(
        rayflow_scenes::load_scene(&spec.scene)
            .with_context(|| format!("scene '{}'", spec.scene))?,
    );
    let (w, h) = spec.size.unwrap_or((scene.width, scene.height));
    let stream = stream_identity(spec, &scene, w, h);

    let sidecar_path = image_io::sidecar_path(out);
    let film_file = film_path(out);
    let existing = if out.exists() || sidecar_path.exists() || film_file.exists() {
        Some(load_existing(out, &sidecar_path, &film_file, &stream)?)
    } else {
        None
    };
    let (start, film, mut sessions) = match existing {
        Some((sidecar, film)) => {
            let spp = sidecar["spp"].as_u64().unwrap_or(0) as u32;
            let sessions = sidecar["sessions"].as_array().cloned().unwrap_or_default();
            (spp, Some(film), sessions)
        }
        None => (0, None, Vec::new()),
    };
    let budget = match add {
        AddSamples::Spp(n) => Some(Budget::Spp(n)),
        AddSamples::Seconds(t) => Some(Budget::Seconds(t)),
        AddSamples::UpTo(n) if n > start => Some(Budget::Spp(n - start)),
        AddSamples::UpTo(_) => None,
    };
    let Some(budget) = budget else {
        // Already enough samples: reuse the file as it is.
        let image = image_io::read_exr(out)?;
        let sidecar: Value = serde_json::from_str(&std::fs::read_to_string(&sidecar_path)?)?;
        return Ok(Reference {
            image,
            sidecar,
            spp: start,
            added: 0,
            resumed: true,
            exr: out.to_path_buf(),
        });
    };
    let resumed = film.is_some();
    let opts = RenderOptions {
        width: w,
        height: h,
        budget,
        progress,
        tile: 16,
        part: None,
    };
    let resume = Resume {
        start_sample: start,
        film,
        whole_passes: true,
    };
    let t0 = Instant::now();
    let report = render_resumed(scene.clone(), v, &opts, &resume)?;
    let added = report.spp.round() as u32;
    ensure!(
        report.spp == added as f64,
        "internal: the reference render stopped inside a pass ({} spp)",
        report.spp
    );
    let spp = start + added;
    let image = report.film.image();
    let (rmse_est, rel_est) = noise_estimate(&report.film);
    sessions.push(json!({
        "first_sample": start,
        "spp": added,
        "seconds": t0.elapsed().as_secs_f64(),
        "mrays_per_s": report.mrays_per_s(),
    }));
    let seconds_total: f64 = sessions.iter().filter_map(|s| s["seconds"].as_f64()).sum();
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    write_film(&film_file, &report.film)?;
    image_io::write_exr(out, &image)?;
    let sidecar = json!({
        "kind": SIDECAR_KIND,
        "version": 1,
        "stream": stream,
        "scene_name": scene.name,
        "spp": spp,
        "next_sample": spp,
        "seconds_total": seconds_total,
        "sessions": sessions,
        "film_file": film_file.file_name().map(|n| n.to_string_lossy().to_string()),
        "mean_luminance": image.mean_luminance(),
        "bad_samples_dropped_last_session": report.bad_samples,
        "noise": {
            "method": "odd/even sample halves: var(mean) ≈ (odd − even)²/4 per pixel and channel",
            "rmse_estimate": rmse_est,
            "rel_mse_estimate": rel_est,
        },
    });
    image_io::write_sidecar(&sidecar_path, &sidecar)?;
    Ok(Reference {
        image,
        sidecar,
        spp,
        added,
        resumed,
        exr: out.to_path_buf(),
    })
}

/// The fields in which two stream identities differ, as "key: file has A, this run has B".
/// The scene as it was spelled is left out: `scene_fingerprint` decides whether it is the
/// same scene, and one file reached by two paths (`../shared/scenes/conference` from the
/// clone, `benches/suites/../../../shared/scenes/conference` from a suite) must resume.
fn stream_differences(old: &Value, new: &Value) -> Vec<String> {
    let (Some(a), Some(b)) = (old.as_object(), new.as_object()) else {
        return if old == new {
            Vec::new()
        } else {
            vec!["not a stream identity".into()]
        };
    };
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).filter(|k| *k != "scene").collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| {
            format!(
                "{k}: file has {}, this run has {}",
                a.get(k).unwrap_or(&Value::Null),
                b.get(k).unwrap_or(&Value::Null)
            )
        })
        .collect()
}

/// Everything that decides the sample sequence and the image; equal identities may resume.
fn stream_identity(spec: &ReferenceSpec, scene: &Scene, w: u32, h: u32) -> Value {
    let v = &spec.variant;
    json!({
        "scene": spec.scene,
        "scene_fingerprint": format!("{:016x}", scene_fingerprint(scene)),
        "width": w,
        "height": h,
        "integrator": v.integrator,
        "seed": v.seed,
        "sampler": serde_json::to_value(&v.sampler).unwrap_or(Value::Null),
        "path": serde_json::to_value(&v.path).unwrap_or(Value::Null),
        "shadow": serde_json::to_value(&v.shadow).unwrap_or(Value::Null),
    })
}

fn load_existing(
    out: &Path,
    sidecar_path: &Path,
    film_file: &Path,
    stream: &Value,
) -> Result<(Value, Film)> {
    let missing: Vec<String> = [out, sidecar_path, film_file]
        .iter()
        .filter(|p| !p.exists())
        .map(|p| p.display().to_string())
        .collect();
    if !missing.is_empty() {
        bail!(
            "{}: an incomplete reference is there ({} missing); delete its files or choose another --out",
            out.display(),
            missing.join(", ")
        );
    }
    let text = std::fs::read_to_string(sidecar_path)
        .with_context(|| format!("reading {}", sidecar_path.display()))?;
    let sidecar: Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a JSON sidecar", sidecar_path.display()))?;
    if sidecar["kind"] != SIDECAR_KIND {
        bail!(
            "{}: not a rayflow reference sidecar (no \"kind\": \"{SIDECAR_KIND}\"); refusing to overwrite {}",
            sidecar_path.display(),
            out.display()
        );
    }
    let diffs = stream_differences(&sidecar["stream"], stream);
    if !diffs.is_empty() {
        bail!(
            "{}: cannot resume, the existing reference has a different sample stream ({}); use another --out or delete it",
            out.display(),
            diffs.join("; ")
        );
    }
    let film = read_film(film_file)?;
    let spp = sidecar["spp"].as_u64().unwrap_or(u64::MAX);
    if film.count.iter().any(|&c| c as u64 != spp) {
        bail!(
            "{}: the film's sample counts do not all equal the sidecar's spp {spp}",
            film_file.display()
        );
    }
    Ok((sidecar, film))
}

/// Relative standard-error estimates of a film from its odd/even sample halves:
/// (rmse_estimate, rel_mse_estimate); see the module docs.
pub fn noise_estimate(film: &Film) -> (f64, f64) {
    let (odd, even) = film.odd_even_images();
    let mean = film.image();
    let (mut sq, mut rel, mut n) = (0.0f64, 0.0f64, 0u64);
    for i in 0..mean.data.len() {
        if film.count[i] < 2 {
            continue;
        }
        for c in 0..3 {
            let d = odd.data[i][c] as f64 - even.data[i][c] as f64;
            let m = mean.data[i][c] as f64;
            let var = d * d / 4.0;
            if var.is_finite() {
                sq += var;
                rel += var / (m * m + REL_MSE_EPS);
                n += 1;
            }
        }
    }
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    ((sq / n as f64).sqrt(), rel / n as f64)
}

const FILM_MAGIC: &[u8; 8] = b"RFFILM01";
const HANDED_OFF_MAGIC: &[u8; 8] = b"RFHAND01";

/// Bytes per pixel of a film's sums: sum, sum_odd, sum_even (4 × f32) and count (u32).
const FILM_PIXEL_BYTES: usize = 3 * 16 + 4;

fn film_sums(f: &Film, bytes: &mut Vec<u8>) {
    for col in [&f.sum, &f.sum_odd, &f.sum_even] {
        for v in col.iter() {
            for x in v.to_array() {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
        }
    }
    for c in &f.count {
        bytes.extend_from_slice(&c.to_le_bytes());
    }
}

/// Writes raw film sums: magic, width, height (u32 LE), then sum, sum_odd, sum_even as
/// 4 × f32 LE per pixel, then count as u32 LE per pixel. A film with samples handed off
/// ([`crate::film::HandedOff`]) continues with a second magic, the hand-off's sample index
/// (u32 LE) and the handed-off samples' sums in the same layout.
pub fn write_film(path: &Path, f: &Film) -> Result<()> {
    let n = f.count.len();
    let mut bytes = Vec::with_capacity(2 * (16 + n * FILM_PIXEL_BYTES));
    bytes.extend_from_slice(FILM_MAGIC);
    bytes.extend_from_slice(&f.width.to_le_bytes());
    bytes.extend_from_slice(&f.height.to_le_bytes());
    film_sums(f, &mut bytes);
    if let Some(h) = &f.handed_off {
        bytes.extend_from_slice(HANDED_OFF_MAGIC);
        bytes.extend_from_slice(&h.from.to_le_bytes());
        film_sums(&h.film, &mut bytes);
    }
    let tmp = path.with_extension("film.tmp");
    let mut file =
        std::fs::File::create(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
    file.write_all(&bytes)
        .with_context(|| format!("writing {}", tmp.display()))?;
    drop(file);
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Reads a film written by [`write_film`]; a short or foreign file is an error naming it.
pub fn read_film(path: &Path) -> Result<Film> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .with_context(|| format!("reading {}", path.display()))?;
    if bytes.len() < 16 || &bytes[..8] != FILM_MAGIC {
        bail!("{}: not a rayflow film file", path.display());
    }
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let (w, h) = (u32_at(8), u32_at(12));
    let n = w as usize * h as usize;
    let one = 16 + n * FILM_PIXEL_BYTES;
    let with_hand_off = one + 12 + n * FILM_PIXEL_BYTES;
    let handed_off = bytes.len() == with_hand_off && &bytes[one..one + 8] == HANDED_OFF_MAGIC;
    if bytes.len() != one && !handed_off {
        bail!(
            "{}: a {w}x{h} film needs {one} bytes ({with_hand_off} with a hand-off), the file has {}",
            path.display(),
            bytes.len()
        );
    }
    let f32_at = |o: usize| f32::from_bits(u32_at(o));
    let sums = |base: usize| -> Film {
        let vec4s = |b: usize| -> Vec<Vec4> {
            (0..n)
                .map(|i| {
                    let o = b + 16 * i;
                    Vec4::new(f32_at(o), f32_at(o + 4), f32_at(o + 8), f32_at(o + 12))
                })
                .collect()
        };
        Film {
            width: w,
            height: h,
            sum: vec4s(base),
            sum_odd: vec4s(base + 16 * n),
            sum_even: vec4s(base + 32 * n),
            count: (0..n).map(|i| u32_at(base + 48 * n + 4 * i)).collect(),
            handed_off: None,
        }
    };
    let mut film = sums(16);
    if handed_off {
        film.handed_off = Some(Box::new(crate::film::HandedOff {
            from: u32_at(one + 8),
            film: sums(one + 12),
        }));
    }
    Ok(film)
}

/// FNV-1a over the scene's camera, geometry, materials and lights: a changed scene file
/// must not be resumed into an old reference.
pub fn scene_fingerprint(scene: &Scene) -> u64 {
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    h.bytes(format!("{:?}", scene.camera).as_bytes());
    for p in &scene.geometry.positions {
        h.f32s(&p.to_array());
    }
    for p in &scene.geometry.normals {
        h.f32s(&p.to_array());
    }
    for t in &scene.geometry.triangles {
        for i in t {
            h.bytes(&i.to_le_bytes());
        }
    }
    for m in &scene.geometry.tri_material {
        h.bytes(&m.to_le_bytes());
    }
    h.bytes(format!("{:?}", scene.materials).as_bytes());
    h.bytes(format!("{:?}", scene.point_lights).as_bytes());
    // Only where present, so the keys of scenes without them stay as they were.
    if !scene.spot_lights.is_empty() {
        h.bytes(format!("{:?}", scene.spot_lights).as_bytes());
    }
    if !scene.directional_lights.is_empty() {
        h.bytes(format!("{:?}", scene.directional_lights).as_bytes());
    }
    h.0
}

struct Fnv(u64);

impl Fnv {
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

/// `rayflow reference`.
pub fn cmd_reference(a: crate::cli::ReferenceArgs) -> Result<()> {
    let mut spec = ReferenceSpec::new(&a.scene, a.size);
    let mut sets = a.set.clone();
    if let Some(s) = a.seed {
        sets.push(format!("seed={s}"));
    }
    spec.variant = spec.variant.with_overrides(&sets)?;
    spec.variant.source = "rayflow reference --set".into();
    let add = match (a.spp, a.time) {
        (Some(n), _) => {
            ensure!(n > 0, "--spp must be at least 1");
            AddSamples::Spp(n)
        }
        (None, Some(t)) => {
            ensure!(
                t > 0.0 && t.is_finite(),
                "--time must be a positive number of seconds"
            );
            AddSamples::Seconds(t)
        }
        (None, None) => bail!("give --spp N or --time SECONDS"),
    };
    let out = match &a.out {
        Some(p) => p.clone(),
        None => {
            let scene = rayflow_scenes::load_scene(&a.scene)?;
            let (w, h) = a.size.unwrap_or((scene.width, scene.height));
            PathBuf::from(format!(
                "{}_{w}x{h}_ref.exr",
                scene.name.replace(['/', ':', ' '], "_")
            ))
        }
    };
    image_io::check_exr_path(&out).map_err(|e| anyhow::anyhow!("--out {e}"))?;
    let r = render_reference(&spec, &out, add, !a.quiet)?;
    println!(
        "reference {}: {} spp ({} added{}), noise estimate relMSE {:.3e}, RMSE {:.3e}, mean luminance {:.6}",
        out.display(),
        r.spp,
        r.added,
        if r.resumed { ", resumed" } else { "" },
        r.sidecar["noise"]["rel_mse_estimate"].as_f64().unwrap_or(f64::NAN),
        r.sidecar["noise"]["rmse_estimate"].as_f64().unwrap_or(f64::NAN),
        r.image.mean_luminance()
    );
    println!(
        "wrote {}, {}, {}",
        out.display(),
        film_path(&out).display(),
        image_io::sidecar_path(&out).display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn film_round_trip_is_exact_and_short_files_are_errors() {
        let n = 6;
        let f = Film {
            width: 3,
            height: 2,
            sum: (0..n).map(|i| Vec4::splat(i as f32 * 0.1 + 1e-7)).collect(),
            sum_odd: (0..n).map(|i| Vec4::splat(i as f32 * 0.3)).collect(),
            sum_even: (0..n)
                .map(|i| Vec4::new(1.0, f32::MIN_POSITIVE, 3.0, i as f32))
                .collect(),
            count: (0..n as u32).collect(),
            handed_off: None,
        };
        let p = std::env::temp_dir().join(format!("rayflow_film_{}.film", std::process::id()));
        write_film(&p, &f).unwrap();
        let g = read_film(&p).unwrap();
        assert_eq!(f.sum, g.sum);
        assert_eq!(f.sum_odd, g.sum_odd);
        assert_eq!(f.sum_even, g.sum_even);
        assert_eq!(f.count, g.count);
        assert!(g.handed_off.is_none());
        // With samples handed off: both sets of sums come back.
        let mut f = f;
        let mut tail = f.clone();
        tail.count.iter_mut().for_each(|c| *c /= 2);
        f.handed_off = Some(Box::new(crate::film::HandedOff {
            from: 7,
            film: tail,
        }));
        write_film(&p, &f).unwrap();
        let g = read_film(&p).unwrap();
        let (ft, gt) = (
            f.handed_off.as_ref().unwrap(),
            g.handed_off.as_ref().unwrap(),
        );
        assert_eq!(
            (ft.from, &ft.film.sum, &ft.film.count),
            (gt.from, &gt.film.sum, &gt.film.count)
        );
        assert_eq!(f.sum_even, g.sum_even);
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
        let e = format!("{:#}", read_film(&p).unwrap_err());
        assert!(e.contains("needs") && e.contains(".film"), "{e}");
        std::fs::remove_file(&p).ok();
    }

    #[test]
    fn noise_estimate_of_a_known_film() {
        // One pixel, 2 samples: odd = 1.2, even = 0.8 in every channel; mean 1.0.
        // var = (0.4)²/4 = 0.04; rel = 0.04 / (1 + 0.01).
        let f = Film {
            width: 1,
            height: 1,
            sum: vec![Vec4::new(2.0, 2.0, 2.0, 0.0)],
            sum_odd: vec![Vec4::new(1.2, 1.2, 1.2, 0.0)],
            sum_even: vec![Vec4::new(0.8, 0.8, 0.8, 0.0)],
            count: vec![2],
            handed_off: None,
        };
        let (rmse, rel) = noise_estimate(&f);
        assert!((rmse - 0.2).abs() < 1e-6, "{rmse}");
        assert!((rel - 0.04 / 1.01).abs() < 1e-6, "{rel}");
    }
}
