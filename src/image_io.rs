//! Image output and input (DESIGN.md §8): linear-RGB float images, OpenEXR read/write,
//! tonemapped 8-bit sRGB PNG or JPEG, raw RGB8 images for maps and heatmaps, and JSON
//! sidecars.
//!
//! File names decide formats, and a name that does not match is an error before anything is
//! written: [`LdrFormat::from_path`] reads `.png`, `.jpg` and `.jpeg` (any case) for 8-bit
//! images, [`check_exr_path`] wants `.exr`. The commands check their output names with them
//! before they render.
//!
//! Conventions: [`RgbImage`] holds *linear* RGB, row-major, pixel (0,0) at the top left —
//! the same conventions as the reference images in `shared/reference` (EXR, channels R,G,B).
//!
//! Tonemap used by [`write_ldr`] and by FLIP ([`crate::metrics::flip`]), see [`tonemap_srgb8`]:
//! `v = clamp(x · 2^exposure, 0, 1)`, then the sRGB OETF (`12.92 v` for `v ≤ 0.0031308`,
//! else `1.055 v^(1/2.4) − 0.055`), then `round(255 · v)`. Non-finite values: NaN → 0,
//! +Inf → 255, −Inf → 0 (so a NaN pixel shows black and never panics).

use std::path::{Path, PathBuf};

/// Linear-RGB float image, row-major, (0,0) top-left; `data.len() == width * height`.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<[f32; 3]>,
}

/// Rec. 709 / sRGB luminance weights (same as `shared/reference/README.md`).
pub const LUMINANCE_WEIGHTS: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// Luminance 0.2126 R + 0.7152 G + 0.0722 B of one pixel, in f64.
#[inline]
pub fn luminance(p: [f32; 3]) -> f64 {
    LUMINANCE_WEIGHTS[0] * p[0] as f64
        + LUMINANCE_WEIGHTS[1] * p[1] as f64
        + LUMINANCE_WEIGHTS[2] * p[2] as f64
}

/// True when all three channels are finite (no NaN, no ±Inf).
#[inline]
pub fn pixel_is_finite(p: [f32; 3]) -> bool {
    p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
}

impl RgbImage {
    /// Black image of `width × height`.
    pub fn new(width: u32, height: u32) -> Self {
        RgbImage {
            width,
            height,
            data: vec![[0.0; 3]; width as usize * height as usize],
        }
    }

    /// Image whose pixel (x, y) is `f(x, y)`.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> [f32; 3]) -> Self {
        let mut data = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        RgbImage {
            width,
            height,
            data,
        }
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> [f32; 3] {
        self.data[y as usize * self.width as usize + x as usize]
    }

    #[inline]
    pub fn set(&mut self, x: u32, y: u32, v: [f32; 3]) {
        let w = self.width as usize;
        self.data[y as usize * w + x as usize] = v;
    }

    /// Mean over all pixels of 0.2126 R + 0.7152 G + 0.0722 B, accumulated in f64.
    /// A NaN/Inf pixel makes the result NaN/Inf (use [`Self::count_nonfinite`] to check);
    /// [`crate::metrics::compare`] reports a mean over the finite pixels instead.
    /// Empty image: 0.
    pub fn mean_luminance(&self) -> f64 {
        if self.data.is_empty() {
            return 0.0;
        }
        let sum: f64 = self.data.iter().map(|&p| luminance(p)).sum();
        sum / self.data.len() as f64
    }

    /// Number of pixels with at least one NaN or ±Inf channel.
    pub fn count_nonfinite(&self) -> u64 {
        self.data.iter().filter(|&&p| !pixel_is_finite(p)).count() as u64
    }

    fn check_len(&self, path: &Path) -> Result<(), ImageError> {
        let expected = self.width as usize * self.height as usize;
        if self.data.len() != expected {
            return Err(ImageError::BufferSize {
                path: path.to_path_buf(),
                width: self.width,
                height: self.height,
                expected,
                got: self.data.len(),
            });
        }
        Ok(())
    }
}

/// Errors of image I/O. Every variant names the file and says what went wrong.
#[derive(thiserror::Error, Debug)]
pub enum ImageError {
    #[error("cannot read EXR file {}: {source}", path.display())]
    ExrRead {
        path: PathBuf,
        source: exr::error::Error,
    },
    #[error("cannot write EXR file {}: {source}", path.display())]
    ExrWrite {
        path: PathBuf,
        source: exr::error::Error,
    },
    #[error("cannot write {format} file {}: {source}", path.display())]
    Encode {
        /// "PNG" or "JPEG".
        format: &'static str,
        path: PathBuf,
        source: image::ImageError,
    },
    #[error("cannot write JSON file {}: {source}", path.display())]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("cannot write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {found}, expected {expected}", path.display())]
    Extension {
        path: PathBuf,
        /// What the name ends with, in words ("extension '.bmp'", "no extension").
        found: String,
        /// The extensions accepted, in words.
        expected: &'static str,
    },
    #[error(
        "cannot write {}: a {width}×{height} image needs {expected} elements, the buffer has {got}",
        path.display()
    )]
    BufferSize {
        path: PathBuf,
        width: u32,
        height: u32,
        expected: usize,
        got: usize,
    },
}

/// The extension of `path` in words, for [`ImageError::Extension`].
fn extension_found(path: &Path) -> String {
    match path.extension() {
        Some(e) => format!("extension '.{}'", e.to_string_lossy()),
        None => "no extension".into(),
    }
}

fn extension_is(path: &Path, names: &[&str]) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| names.iter().any(|n| e.eq_ignore_ascii_case(n)))
}

/// An EXR output's name must end in `.exr` (any case): [`write_exr`] writes nothing else.
pub fn check_exr_path(path: &Path) -> Result<(), ImageError> {
    if extension_is(path, &["exr"]) {
        Ok(())
    } else {
        Err(ImageError::Extension {
            path: path.to_path_buf(),
            found: extension_found(path),
            expected: ".exr",
        })
    }
}

/// The 8-bit formats an image name may ask for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LdrFormat {
    Png,
    /// Baseline JPEG at quality [`JPEG_QUALITY`].
    Jpeg,
}

/// Quality (1–100) of the JPEGs [`write_rgb8`] writes.
pub const JPEG_QUALITY: u8 = 95;

impl LdrFormat {
    /// The format an 8-bit image's name asks for: `.png`, or `.jpg` / `.jpeg` (any case);
    /// any other name is an [`ImageError::Extension`].
    pub fn from_path(path: &Path) -> Result<LdrFormat, ImageError> {
        if extension_is(path, &["png"]) {
            Ok(LdrFormat::Png)
        } else if extension_is(path, &["jpg", "jpeg"]) {
            Ok(LdrFormat::Jpeg)
        } else {
            Err(ImageError::Extension {
                path: path.to_path_buf(),
                found: extension_found(path),
                expected: ".png, .jpg or .jpeg",
            })
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            LdrFormat::Png => "PNG",
            LdrFormat::Jpeg => "JPEG",
        }
    }
}

/// Writes `img` as an OpenEXR file with float32 channels R, G, B (no alpha), lossless
/// compression. Reading it back with [`read_exr`] gives the same bits. The name must end in
/// `.exr` ([`check_exr_path`]).
pub fn write_exr(path: &Path, img: &RgbImage) -> Result<(), ImageError> {
    check_exr_path(path)?;
    img.check_len(path)?;
    use exr::prelude::*;
    let w = img.width as usize;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let p = img.data[y * w + x];
        (p[0], p[1], p[2])
    });
    // Blocks compressed on one thread, in order: the same image gives the same file bytes
    // whatever the thread count (parallel compression may write its blocks in any order).
    Image::from_channels((w, img.height as usize), channels)
        .write()
        .non_parallel()
        .to_file(path)
        .map_err(|source| ImageError::ExrWrite {
            path: path.to_path_buf(),
            source,
        })
}

/// Reads the R, G, B channels (any of f16/f32/u32 samples, converted to f32) of the first
/// layer that has them, at the largest resolution level. Other channels (e.g. A) are ignored.
/// Errors (missing file, not an EXR, truncated, no R/G/B channels) name the file.
pub fn read_exr(path: &Path) -> Result<RgbImage, ImageError> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            |res: Vec2<usize>, _| RgbImage::new(res.width() as u32, res.height() as u32),
            |img: &mut RgbImage, pos: Vec2<usize>, (r, g, b): (f32, f32, f32)| {
                let w = img.width as usize;
                img.data[pos.y() * w + pos.x()] = [r, g, b];
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|source| ImageError::ExrRead {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(image.layer_data.channel_data.pixels)
}

/// sRGB OETF (linear → encoded) of a value already clamped to [0, 1].
#[inline]
pub fn srgb_oetf(v: f32) -> f32 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// 8-bit code of a linear value in [0, 1]: round(255 · OETF(v)), computed with `powf`.
#[inline]
fn srgb8_code_direct(v: f32) -> u8 {
    (srgb_oetf(v) * 255.0 + 0.5) as u8
}

/// `T[k−1]` = the smallest f32 in [0, 1] whose code is ≥ k (k = 1..=255), found by bisection
/// over the f32 bit patterns with [`srgb8_code_direct`]; the code of `v` is then the number of
/// thresholds ≤ `v`, the same as the direct formula (tested) but without a `powf` per value.
fn srgb8_thresholds() -> &'static [f32; 255] {
    static T: std::sync::OnceLock<[f32; 255]> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        std::array::from_fn(|i| {
            let k = (i + 1) as u8;
            let (mut lo, mut hi) = (0u32, 1.0f32.to_bits()); // code(hi) = 255 >= k
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if srgb8_code_direct(f32::from_bits(mid)) >= k {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            f32::from_bits(lo)
        })
    })
}

/// Buckets of [0, 1] for the first guess of a code; each bucket spans less than one code step.
const TONEMAP_BUCKETS: usize = 4096;

struct TonemapTable {
    /// `thresholds[k−1]`: smallest value whose code is ≥ k; `thresholds[255]` = +∞.
    thresholds: [f32; 256],
    /// Code of the lower end of each bucket (≤ the code of any value in the bucket).
    start: Vec<u8>,
}

fn tonemap_table() -> &'static TonemapTable {
    static T: std::sync::OnceLock<TonemapTable> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        let th = srgb8_thresholds();
        let start: Vec<u8> = (0..TONEMAP_BUCKETS)
            .map(|b| {
                let lo = b as f32 / TONEMAP_BUCKETS as f32;
                th.partition_point(|&t| t <= lo) as u8
            })
            .collect();
        let mut thresholds = [f32::INFINITY; 256];
        thresholds[..255].copy_from_slice(th);
        // the bucket property the lookup relies on
        for (b, &s) in start.iter().enumerate() {
            let hi = (b + 1) as f32 / TONEMAP_BUCKETS as f32;
            assert!(
                th.partition_point(|&t| t < hi) <= s as usize + 1,
                "tonemap bucket {b}"
            );
        }
        TonemapTable { thresholds, start }
    })
}

/// Tonemaps one linear value to 8-bit sRGB: `v = x · scale` clamped to [0,1], then
/// round(255 · OETF(v)). NaN → 0, +Inf → 255, −Inf → 0.
#[inline]
pub fn tonemap_channel(x: f32, scale: f32) -> u8 {
    tonemap_with(tonemap_table(), x, scale)
}

#[inline]
fn tonemap_with(t: &TonemapTable, x: f32, scale: f32) -> u8 {
    let v = x * scale;
    if v.is_nan() {
        return 0;
    }
    let v = v.clamp(0.0, 1.0);
    // v · 4096 rounds down to a bucket whose lower end is ≤ v (or to 4096 for v = 1)
    let b = ((v * TONEMAP_BUCKETS as f32) as usize).min(TONEMAP_BUCKETS - 1);
    // A bucket spans less than one code step (the OETF's steepest slope is 12.92·255 codes per
    // unit, under 4096), so at most one threshold lies inside it.
    let code = t.start[b] as usize;
    (code + (v >= t.thresholds[code]) as usize) as u8
}

/// The tonemap of [`write_ldr`] (and of FLIP, with exposure 0) as a packed RGB8 buffer,
/// row-major, `3 · width · height` bytes: each channel scaled by `2^exposure`, clamped to
/// [0, 1], sRGB OETF, rounded to 8 bits.
pub fn tonemap_srgb8(img: &RgbImage, exposure: f32) -> Vec<u8> {
    use rayon::prelude::*;
    let scale = exposure.exp2();
    let th = tonemap_table();
    let mut out = vec![0u8; img.data.len() * 3];
    out.par_chunks_mut(3 * 4096)
        .zip(img.data.par_chunks(4096))
        .for_each(|(o, px)| {
            for (o, p) in o.chunks_exact_mut(3).zip(px) {
                o[0] = tonemap_with(th, p[0], scale);
                o[1] = tonemap_with(th, p[1], scale);
                o[2] = tonemap_with(th, p[2], scale);
            }
        });
    out
}

/// Writes a tonemapped 8-bit sRGB image (see [`tonemap_srgb8`]); `exposure` in stops. The
/// format follows the name ([`LdrFormat::from_path`]): PNG, or JPEG for `.jpg` / `.jpeg`.
pub fn write_ldr(path: &Path, img: &RgbImage, exposure: f32) -> Result<(), ImageError> {
    LdrFormat::from_path(path)?;
    img.check_len(path)?;
    write_rgb8(path, img.width, img.height, &tonemap_srgb8(img, exposure))
}

/// [`write_ldr`] for a name that must end in `.png`.
pub fn write_png(path: &Path, img: &RgbImage, exposure: f32) -> Result<(), ImageError> {
    require_png(path)?;
    write_ldr(path, img, exposure)
}

/// Writes packed RGB8 bytes (`3 · w · h`, row-major, top row first) unchanged as a PNG, or
/// as a JPEG when the name ends in `.jpg` / `.jpeg` ([`LdrFormat::from_path`]).
pub fn write_rgb8(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), ImageError> {
    let format = LdrFormat::from_path(path)?;
    let expected = 3 * w as usize * h as usize;
    if rgb.len() != expected {
        return Err(ImageError::BufferSize {
            path: path.to_path_buf(),
            width: w,
            height: h,
            expected,
            got: rgb.len(),
        });
    }
    let err = |source| ImageError::Encode {
        format: format.name(),
        path: path.to_path_buf(),
        source,
    };
    match format {
        LdrFormat::Png => image::save_buffer_with_format(
            path,
            rgb,
            w,
            h,
            image::ColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(err),
        LdrFormat::Jpeg => {
            use image::ImageEncoder;
            let file = std::fs::File::create(path).map_err(|source| ImageError::Io {
                path: path.to_path_buf(),
                source,
            })?;
            let mut out = std::io::BufWriter::new(file);
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY)
                .write_image(rgb, w, h, image::ExtendedColorType::Rgb8)
                .map_err(err)?;
            std::io::Write::flush(&mut out).map_err(|source| ImageError::Io {
                path: path.to_path_buf(),
                source,
            })
        }
    }
}

/// [`write_rgb8`] for a name that must end in `.png`.
pub fn write_png_rgb8(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), ImageError> {
    require_png(path)?;
    write_rgb8(path, w, h, rgb)
}

fn require_png(path: &Path) -> Result<(), ImageError> {
    if extension_is(path, &["png"]) {
        Ok(())
    } else {
        Err(ImageError::Extension {
            path: path.to_path_buf(),
            found: extension_found(path),
            expected: ".png",
        })
    }
}

/// Writes `value` as pretty-printed JSON (with a trailing newline).
pub fn write_sidecar(path: &Path, value: &serde_json::Value) -> Result<(), ImageError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|source| ImageError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    text.push('\n');
    std::fs::write(path, text).map_err(|source| ImageError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The sidecar of an image: same path with the extension replaced by `json`
/// (`out.exr` → `out.json`, `dir/img` → `dir/img.json`).
pub fn sidecar_path(image_path: &Path) -> PathBuf {
    image_path.with_extension("json")
}
