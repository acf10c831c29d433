//! A render in parts and their merge: `rayflow render … --spp S --exr part_K.exr --part K/N`
//! renders the pixels that device K of N would trace (`session::Devices::part`), and writes
//! the partial EXR, its raw film sums (`.film`) and its sidecar, whose `part` object holds the
//! part and the render's identity (the scene's fingerprint, the film size, the samples and
//! the whole variant). `rayflow merge part_*.exr -o image.exr` checks that the parts belong to
//! one render (one identity, every K of N exactly once, no pixel in two parts) before it
//! writes anything, then adds their films: every pixel's samples were added on one part in
//! ascending order and the other parts hold exact zeros there, so the merged image is the
//! one-process render's, bit for bit. `rayflow render … --samples A..B --exr range.exr`
//! renders samples A..B of every pixel instead (for references); the merge of such ranges
//! checks that they cover 0..N once each and adds their sums.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use rayflow_kernels::config::Variant;
use rayflow_scenes::Scene;
use serde_json::{json, Value};

use crate::image_io;
use crate::reference::{film_path, read_film, scene_fingerprint, write_film};
use crate::render::{Film, Part, RenderReport};

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The parts' EXR files (`render --part K/N --exr …`); each one's .film and .json lie
    /// beside it.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// The merged image, a name ending in .exr; its .film and .json go beside it.
    #[arg(short = 'o', long)]
    pub output: PathBuf,
}

/// The `part` object of a part's sidecar.
pub fn part_json(part: Part, scene: &Scene, variant: &Variant, report: &RenderReport) -> Value {
    json!({
        "index": part.index,
        "count": part.count,
        "identity": {
            "scene_fingerprint": format!("{:016x}", scene_fingerprint(scene)),
            "width": report.film.width,
            "height": report.film.height,
            "spp": report.spp,
            "variant": serde_json::to_value(variant).unwrap_or(Value::Null),
        },
    })
}

/// The `part` object of a sample-range part's sidecar (`render --samples A..B`): the range
/// and the render's identity, which has no sample count (each range has its own).
pub fn sample_part_json(
    (first, end): (u32, u32),
    scene: &Scene,
    variant: &Variant,
    report: &RenderReport,
) -> Value {
    json!({
        "samples": [first, end],
        "identity": {
            "scene_fingerprint": format!("{:016x}", scene_fingerprint(scene)),
            "width": report.film.width,
            "height": report.film.height,
            "variant": serde_json::to_value(variant).unwrap_or(Value::Null),
        },
    })
}

/// One part as read back: its file, index, count (or sample range) and identity, and its
/// film.
struct PartFile {
    exr: PathBuf,
    index: u64,
    count: u64,
    /// A sample-range part's samples A..B; None for a part of the image.
    samples: Option<(u64, u64)>,
    identity: Value,
    film: Film,
}

fn read_part(exr: &Path) -> Result<PartFile> {
    let sidecar = image_io::sidecar_path(exr);
    let text = std::fs::read_to_string(&sidecar)
        .with_context(|| format!("{}: its sidecar {}", exr.display(), sidecar.display()))?;
    let v: Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", sidecar.display()))?;
    let Some(part) = v.get("part") else {
        bail!(
            "{}: not a part of a render (its sidecar {} has no 'part'; render with --part K/N)",
            exr.display(),
            sidecar.display()
        );
    };
    let num = |k: &str| {
        part.get(k)
            .and_then(Value::as_u64)
            .with_context(|| format!("{}: 'part.{k}' missing or not a count", sidecar.display()))
    };
    let samples = match part.get("samples") {
        None => None,
        Some(r) => {
            let r = r.as_array().filter(|r| r.len() == 2);
            let (a, b) = r
                .and_then(|r| Some((r[0].as_u64()?, r[1].as_u64()?)))
                .filter(|(a, b)| a < b)
                .with_context(|| {
                    format!(
                        "{}: 'part.samples' is not [A, B] with A < B",
                        sidecar.display()
                    )
                })?;
            Some((a, b))
        }
    };
    let (index, count) = match samples {
        Some(_) => (0, 0),
        None => (num("index")?, num("count")?),
    };
    let identity = part
        .get("identity")
        .cloned()
        .with_context(|| format!("{}: 'part.identity' missing", sidecar.display()))?;
    let film =
        read_film(&film_path(exr)).with_context(|| format!("{}: its film sums", exr.display()))?;
    Ok(PartFile {
        exr: exr.to_path_buf(),
        index,
        count,
        samples,
        identity,
        film,
    })
}

/// The keys whose values differ between two identities, for the error.
fn differences(a: &Value, b: &Value, prefix: &str, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for k in x.keys().chain(y.keys().filter(|k| !x.contains_key(*k))) {
                let null = Value::Null;
                let name = format!("{prefix}{k}");
                differences(
                    x.get(k).unwrap_or(&null),
                    y.get(k).unwrap_or(&null),
                    &format!("{name}."),
                    out,
                );
            }
        }
        _ if a != b => out.push(format!(
            "{} ({a} against {b})",
            prefix.trim_end_matches('.')
        )),
        _ => {}
    }
}

/// The film of the render the parts at `paths` make up, after checking that they belong to
/// one render: one identity, every part of it exactly once, no pixel traced in two.
pub fn merge(paths: &[PathBuf]) -> Result<(Film, Value)> {
    let first = read_part(paths.first().context("no parts to merge")?)?;
    let mut seen: BTreeMap<u64, PathBuf> = BTreeMap::new();
    let n = first.film.count.len();
    let mut film = Film::empty(first.film.width, first.film.height);
    anyhow::ensure!(
        film.count.len() == n,
        "{}: a film of {n} pixels",
        first.exr.display()
    );
    let identity = first.identity.clone();
    let count = first.count;
    let mut parts = vec![first];
    for p in &paths[1..] {
        parts.push(read_part(p)?);
    }
    if parts.iter().any(|p| p.samples.is_some()) {
        return merge_sample_ranges(parts, film);
    }
    for p in &parts {
        if p.count != count {
            bail!(
                "{}: not a part of the same render as {}: the part count ({} against {count})",
                p.exr.display(),
                parts[0].exr.display(),
                p.count
            );
        }
        check_same_render(p, &parts[0], &film)?;
        if p.index >= count {
            bail!(
                "{}: part {} of {count} is out of range",
                p.exr.display(),
                p.index
            );
        }
        if let Some(other) = seen.insert(p.index, p.exr.clone()) {
            bail!(
                "{}: part {}/{count} is given twice (also {})",
                p.exr.display(),
                p.index,
                other.display()
            );
        }
        let f = &p.film;
        if let Some(i) = (0..f.count.len()).find(|&i| f.count[i] > 0 && film.count[i] > 0) {
            bail!(
                "{}: pixel ({}, {}) was traced by another part too",
                p.exr.display(),
                i as u32 % film.width,
                i as u32 / film.width
            );
        }
        film.add(f);
    }
    let missing: Vec<String> = (0..count)
        .filter(|k| !seen.contains_key(k))
        .map(|k| format!("{k}/{count}"))
        .collect();
    if !missing.is_empty() {
        bail!(
            "{} parts given, {count} make the render: missing {}",
            parts.len(),
            missing.join(", ")
        );
    }
    Ok((film, identity))
}

/// `p` belongs to the render of `first`: the same identity (else the keys that differ) and
/// a film of `film`'s size.
fn check_same_render(p: &PartFile, first: &PartFile, film: &Film) -> Result<()> {
    if p.identity != first.identity {
        let mut diff = Vec::new();
        differences(&p.identity, &first.identity, "", &mut diff);
        bail!(
            "{}: not a part of the same render as {}: {}",
            p.exr.display(),
            first.exr.display(),
            diff.join(", ")
        );
    }
    let f = &p.film;
    if (f.width, f.height) != (film.width, film.height) || f.count.len() != film.count.len() {
        bail!(
            "{}: a film of {}x{} in a render of {}x{}",
            p.exr.display(),
            f.width,
            f.height,
            film.width,
            film.height
        );
    }
    Ok(())
}

/// The film of sample-range parts (`render --samples A..B`): one identity, the ranges
/// covering 0..N once each, their sums added. Unlike the parts of an image, every pixel's
/// sums come from several parts, so the merge agrees with the one-process film up to the
/// float rounding of adding partial sums.
fn merge_sample_ranges(mut parts: Vec<PartFile>, mut film: Film) -> Result<(Film, Value)> {
    for p in &parts {
        if p.samples.is_none() {
            bail!(
                "{}: a part of the image among sample-range parts ({}): merge one kind",
                p.exr.display(),
                parts[0].exr.display()
            );
        }
        check_same_render(p, &parts[0], &film)?;
    }
    let identity = parts[0].identity.clone();
    parts.sort_by_key(|p| p.samples);
    let mut end = 0;
    for (k, p) in parts.iter().enumerate() {
        let (a, b) = p.samples.unwrap_or_default();
        if a < end {
            bail!(
                "{}: samples {a}..{b} overlap {} (samples up to {end})",
                p.exr.display(),
                parts[k - 1].exr.display()
            );
        }
        if a > end {
            bail!(
                "{}: samples {end}..{a} are missing before it",
                p.exr.display()
            );
        }
        end = b;
        film.add(&p.film);
    }
    Ok((film, identity))
}

pub fn cmd_merge(a: MergeArgs) -> Result<()> {
    // Nothing is written unless every check passes.
    image_io::check_exr_path(&a.output).map_err(|e| anyhow::anyhow!("-o {e}"))?;
    let (film, identity) = merge(&a.parts)?;
    let image = film.image();
    image_io::write_exr(&a.output, &image)?;
    let film_file = film_path(&a.output);
    write_film(&film_file, &film)?;
    let sidecar = image_io::sidecar_path(&a.output);
    image_io::write_sidecar(
        &sidecar,
        &json!({
            "merged_parts": a.parts.len(),
            "identity": identity,
            "mean_luminance": image.mean_luminance(),
        }),
    )?;
    println!(
        "merged {} parts into {} ({}x{})",
        a.parts.len(),
        a.output.display(),
        film.width,
        film.height
    );
    for p in [&a.output, &film_file, &sidecar] {
        println!("wrote {}", p.display());
    }
    Ok(())
}
