//! Charts for benchmark and study results, each written as SVG and PNG side by side.
//!
//! Three kinds: a grouped bar chart ([`bar_chart`]), a log-log line chart with error bars
//! ([`loglog_chart`]) and a stacked bar chart ([`stacked_bar_chart`], e.g. per-stage time).
//! Every function takes the output path *without* extension and writes `PATH.svg` and
//! `PATH.png`. PNG text is drawn with DejaVu Sans, compiled into the binary
//! (`assets/fonts`, Bitstream Vera licence next to it), so PNGs need no system fonts.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Pixel size of every chart (SVG user units and PNG pixels).
pub const CHART_SIZE: (u32, u32) = (1024, 640);

static DEJAVU_SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Registers the compiled-in font as "sans-serif", which plotters uses by default.
fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    if ok {
        Ok(())
    } else {
        bail!("the compiled-in DejaVu Sans font could not be parsed")
    }
}

/// A distinct colour per series index: Tableau 10, then the ten lighter Tableau 20 hues
/// (a suite plot has up to ~15 variants; with Tableau 10 alone the 11th line took the 1st
/// line's colour), then repeating.
pub fn series_colour(i: usize) -> RGBColor {
    const TAB20: [(u8, u8, u8); 20] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
        (174, 199, 232),
        (255, 187, 120),
        (152, 223, 138),
        (255, 152, 150),
        (197, 176, 213),
        (196, 156, 148),
        (247, 182, 210),
        (199, 199, 199),
        (219, 219, 141),
        (158, 218, 229),
    ];
    let (r, g, b) = TAB20[i % TAB20.len()];
    RGBColor(r, g, b)
}

fn with_ext(base: &Path, ext: &str) -> PathBuf {
    let mut s = base.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Both renderings of one chart; each closure draws onto its backend's root area.
fn write_svg_png(
    base: &Path,
    draw_svg: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
    draw_png: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    ensure_font()?;
    if let Some(dir) = base.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let svg_path = with_ext(base, "svg");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, CHART_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        draw_svg(&root)?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    std::fs::write(&svg_path, svg).with_context(|| format!("writing {}", svg_path.display()))?;

    let png_path = with_ext(base, "png");
    let (w, h) = CHART_SIZE;
    let mut rgb = vec![0u8; 3 * w as usize * h as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, CHART_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        draw_png(&root)?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    crate::image_io::write_png_rgb8(&png_path, w, h, &rgb)?;
    Ok(())
}

fn check_finite(what: &str, v: f64) -> Result<()> {
    if !v.is_finite() {
        bail!("{what}: value {v} is not finite; a chart needs finite numbers");
    }
    Ok(())
}

/// Grouped bar chart: one cluster per group (x axis), one bar per series label inside each
/// cluster, one colour per series label (legend). `groups = [(group, [(series, value)])]`.
/// Writes `path_without_ext.svg` and `.png`.
pub fn bar_chart(
    path_without_ext: impl AsRef<Path>,
    title: &str,
    y_label: &str,
    groups: &[(String, Vec<(String, f64)>)],
) -> Result<()> {
    let series = series_names(groups.iter().map(|(_, v)| v));
    let mut lo = 0.0f64;
    let mut hi = 0.0f64;
    for (g, bars) in groups {
        for (s, v) in bars {
            check_finite(
                &format!("bar chart '{title}', group '{g}', series '{s}'"),
                *v,
            )?;
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if groups.is_empty() || series.is_empty() {
        bail!("bar chart '{title}': no data");
    }
    let (lo, hi) = padded_range(lo, hi);
    let spec = BarSpec {
        title,
        y_label,
        groups,
        series: &series,
        y: (lo, hi),
        stacked: false,
    };
    let base = path_without_ext.as_ref();
    write_svg_png(base, |r| draw_bars(r, &spec), |r| draw_bars(r, &spec))
        .with_context(|| format!("bar chart {}", base.display()))
}

/// Stacked bar chart: one bar per entry (x axis), its segments stacked bottom-up in the
/// order of the first appearance of each segment label, one colour per segment label.
/// `bars = [(bar, [(segment, value ≥ 0)])]`, e.g. per-stage seconds per variant.
pub fn stacked_bar_chart(
    path_without_ext: impl AsRef<Path>,
    title: &str,
    y_label: &str,
    bars: &[(String, Vec<(String, f64)>)],
) -> Result<()> {
    let series = series_names(bars.iter().map(|(_, v)| v));
    let mut hi = 0.0f64;
    for (b, segs) in bars {
        let mut total = 0.0;
        for (s, v) in segs {
            check_finite(
                &format!("stacked chart '{title}', bar '{b}', segment '{s}'"),
                *v,
            )?;
            if *v < 0.0 {
                bail!("stacked chart '{title}', bar '{b}', segment '{s}': {v} is negative");
            }
            total += v;
        }
        hi = hi.max(total);
    }
    if bars.is_empty() || series.is_empty() {
        bail!("stacked chart '{title}': no data");
    }
    let (lo, hi) = padded_range(0.0, hi);
    let spec = BarSpec {
        title,
        y_label,
        groups: bars,
        series: &series,
        y: (lo, hi),
        stacked: true,
    };
    let base = path_without_ext.as_ref();
    write_svg_png(base, |r| draw_bars(r, &spec), |r| draw_bars(r, &spec))
        .with_context(|| format!("stacked bar chart {}", base.display()))
}

/// One point of a line series with its error bar (`y_lo ≤ y ≤ y_hi`; equal when no spread).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrPoint {
    pub x: f64,
    pub y: f64,
    pub y_lo: f64,
    pub y_hi: f64,
}

impl ErrPoint {
    /// A point without an error bar.
    pub fn exact(x: f64, y: f64) -> Self {
        ErrPoint {
            x,
            y,
            y_lo: y,
            y_hi: y,
        }
    }
}

/// A labelled line of [`loglog_chart`].
#[derive(Clone, Debug, PartialEq)]
pub struct LineSeries {
    pub label: String,
    pub points: Vec<ErrPoint>,
}

/// Log-log line chart, one line per series (points joined in x order), markers and vertical
/// error bars from `y_lo` to `y_hi`. Every x and y must be positive and finite.
pub fn loglog_chart(
    path_without_ext: impl AsRef<Path>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[LineSeries],
) -> Result<()> {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut sorted = Vec::with_capacity(series.len());
    for s in series {
        for p in &s.points {
            for (what, v) in [("x", p.x), ("y", p.y), ("y_lo", p.y_lo), ("y_hi", p.y_hi)] {
                if !(v.is_finite() && v > 0.0) {
                    bail!(
                        "log-log chart '{title}', series '{}': {what} = {v} must be positive and finite",
                        s.label
                    );
                }
            }
            xr = (xr.0.min(p.x), xr.1.max(p.x));
            yr = (yr.0.min(p.y_lo), yr.1.max(p.y_hi));
        }
        let mut pts = s.points.clone();
        pts.sort_by(|a, b| a.x.total_cmp(&b.x));
        sorted.push(LineSeries {
            label: s.label.clone(),
            points: pts,
        });
    }
    if !xr.0.is_finite() {
        bail!("log-log chart '{title}': no data");
    }
    let spec = LogLogSpec {
        title,
        x_label,
        y_label,
        series: &sorted,
        x: log_padded(xr),
        y: log_padded(yr),
    };
    let base = path_without_ext.as_ref();
    write_svg_png(base, |r| draw_loglog(r, &spec), |r| draw_loglog(r, &spec))
        .with_context(|| format!("log-log chart {}", base.display()))
}

// ---------------------------------------------------------------------------------------

fn series_names<'a>(lists: impl Iterator<Item = &'a Vec<(String, f64)>>) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for l in lists {
        for (s, _) in l {
            if !names.contains(s) {
                names.push(s.clone());
            }
        }
    }
    names
}

fn padded_range(lo: f64, hi: f64) -> (f64, f64) {
    let span = (hi - lo).max(1e-12);
    let lo = if lo < 0.0 { lo - 0.05 * span } else { lo };
    let hi = if hi > 0.0 { hi + 0.08 * span } else { hi };
    if hi <= lo {
        (lo, lo + 1.0)
    } else {
        (lo, hi)
    }
}

/// A range widened by 15 % on each side in log space (a degenerate range by 2× each way).
fn log_padded((lo, hi): (f64, f64)) -> std::ops::Range<f64> {
    if hi <= lo * 1.000_001 {
        return lo / 2.0..hi * 2.0;
    }
    let f = (hi / lo).powf(0.08);
    lo / f..hi * f
}

struct BarSpec<'a> {
    title: &'a str,
    y_label: &'a str,
    groups: &'a [(String, Vec<(String, f64)>)],
    series: &'a [String],
    y: (f64, f64),
    stacked: bool,
}

fn caption_font() -> TextStyle<'static> {
    ("sans-serif", 24).into_font().into()
}

fn draw_bars<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &BarSpec) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    let n = s.groups.len();
    let names: Vec<String> = s.groups.iter().map(|(g, _)| g.clone()).collect();
    let mut chart = ChartBuilder::on(root)
        .caption(s.title, caption_font())
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d(-0.5f64..n as f64 - 0.5, s.y.0..s.y.1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n.max(1))
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
                names[i as usize].clone()
            } else {
                String::new()
            }
        })
        .y_desc(s.y_label)
        .label_style(("sans-serif", 15))
        .x_label_style(("sans-serif", x_label_size(&names)))
        .axis_desc_style(("sans-serif", 15))
        .draw()
        .map_err(e)?;
    let k = s.series.len();
    let cluster = 0.8;
    let width = if s.stacked {
        cluster
    } else {
        cluster / k as f64
    };
    for (si, name) in s.series.iter().enumerate() {
        let colour = series_colour(si);
        let mut rects = Vec::new();
        for (gi, (_, vals)) in s.groups.iter().enumerate() {
            let Some(&(_, v)) = vals.iter().find(|(n, _)| n == name) else {
                continue;
            };
            let (x0, y0, y1) = if s.stacked {
                let below: f64 = vals
                    .iter()
                    .filter(|(n, _)| s.series.iter().position(|m| m == n) < Some(si))
                    .map(|(_, v)| v)
                    .sum();
                (gi as f64 - cluster / 2.0, below, below + v)
            } else {
                (gi as f64 - cluster / 2.0 + si as f64 * width, 0.0, v)
            };
            rects.push(Rectangle::new(
                [(x0, y0), (x0 + width, y1)],
                colour.filled(),
            ));
        }
        chart
            .draw_series(rects)
            .map_err(e)?
            .label(name.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 12, y + 6)], colour.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(e)?;
    Ok(())
}

/// Font size at which the group names fit side by side under their clusters (9 to 15 px;
/// plotters' DejaVu Sans at size s averages about 0.48 s per character).
fn x_label_size(names: &[String]) -> u32 {
    let plot_width = CHART_SIZE.0 as f64 - 130.0;
    let per_group = plot_width / names.len().max(1) as f64;
    let longest = names
        .iter()
        .map(|n| n.chars().count())
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    (per_group * 0.9 / (0.48 * longest)).clamp(10.0, 15.0) as u32
}

struct LogLogSpec<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    series: &'a [LineSeries],
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
}

fn draw_loglog<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &LogLogSpec) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    let mut chart = ChartBuilder::on(root)
        .caption(s.title, caption_font())
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(90)
        .build_cartesian_2d(s.x.clone().log_scale(), s.y.clone().log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(s.x_label)
        .y_desc(s.y_label)
        .x_labels(8)
        .y_labels(10)
        .x_label_formatter(&|v| format_tick(*v))
        .y_label_formatter(&|v| format_tick(*v))
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(e)?;
    for (i, line) in s.series.iter().enumerate() {
        let colour = series_colour(i);
        let style = ShapeStyle::from(colour).stroke_width(2);
        chart
            .draw_series(LineSeries_::new(
                line.points.iter().map(|p| (p.x, p.y)),
                style,
            ))
            .map_err(e)?
            .label(line.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        chart
            .draw_series(
                line.points
                    .iter()
                    .map(|p| ErrorBar::new_vertical(p.x, p.y_lo, p.y, p.y_hi, style, 8)),
            )
            .map_err(e)?;
        chart
            .draw_series(
                line.points
                    .iter()
                    .map(|p| Circle::new((p.x, p.y), 4, colour.filled())),
            )
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        // error falls with time: the lower left of an error-vs-time plot is empty
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(e)?;
    Ok(())
}

use plotters::series::LineSeries as LineSeries_;

/// Compact tick text: 3 significant digits, scientific outside [1e-3, 1e4).
fn format_tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e4).contains(&a) {
        format!("{v:.1e}")
    } else {
        let digits = (2 - a.log10().floor() as i32).max(0) as usize;
        let t = format!("{v:.digits$}");
        if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_text() {
        assert_eq!(format_tick(0.0123), "0.0123");
        assert_eq!(format_tick(0.0100), "0.01");
        assert_eq!(format_tick(200.0), "200");
        assert_eq!(format_tick(12.3), "12.3");
        assert_eq!(format_tick(1.5e-5), "1.5e-5");
    }

    #[test]
    fn twenty_series_get_twenty_distinct_colours() {
        // The paper suites plot 13–15 variants on one chart: none may share a colour.
        let c: Vec<(u8, u8, u8)> = (0..20)
            .map(|i| {
                let RGBColor(r, g, b) = series_colour(i);
                (r, g, b)
            })
            .collect();
        for i in 0..c.len() {
            for j in i + 1..c.len() {
                assert_ne!(c[i], c[j], "series {i} and {j} share a colour");
            }
        }
    }

    fn png_has_text_pixels(path: &Path) -> usize {
        // Count dark (text or axis) pixels in the caption band, which holds only the title.
        let img = image::open(path).expect("png").to_rgb8();
        (0..img.width())
            .flat_map(|x| (4..30).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 128))
            .count()
    }

    /// Keep the charts this test writes (`rayflow_plot_PID` in the system's temp folder) to
    /// look at them; a failing test keeps them anyway, as it never reaches the clean-up.
    const KEEP_PLOTS: bool = false;

    #[test]
    fn all_three_charts_write_svg_and_png_with_text() {
        let dir = std::env::temp_dir().join(format!("rayflow_plot_{}", std::process::id()));
        let groups = vec![
            (
                "cornell".to_string(),
                vec![("bvh2".to_string(), 3.0), ("kd".to_string(), 2.0)],
            ),
            (
                "teapot".to_string(),
                vec![("bvh2".to_string(), 5.0), ("kd".to_string(), 4.5)],
            ),
        ];
        bar_chart(dir.join("bars"), "Mrays/s by scene", "Mrays/s", &groups).unwrap();
        stacked_bar_chart(dir.join("stacked"), "Stage time", "seconds", &groups).unwrap();
        let series = vec![LineSeries {
            label: "path".into(),
            points: vec![
                ErrPoint {
                    x: 0.1,
                    y: 1e-2,
                    y_lo: 8e-3,
                    y_hi: 1.2e-2,
                },
                ErrPoint::exact(1.0, 1e-3),
            ],
        }];
        loglog_chart(
            dir.join("loglog"),
            "Error vs time",
            "seconds",
            "relMSE",
            &series,
        )
        .unwrap();
        for name in ["bars", "stacked", "loglog"] {
            let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
            assert!(svg.contains("<svg") && svg.contains("<text"), "{name}.svg");
            // No text would mean the font was not found (plotters then draws nothing).
            let dark = png_has_text_pixels(&dir.join(format!("{name}.png")));
            assert!(dark > 50, "{name}.png caption has {dark} dark pixels");
        }
        assert!(std::fs::read_to_string(dir.join("bars.svg"))
            .unwrap()
            .contains("teapot"));
        let bad = vec![LineSeries {
            label: "x".into(),
            points: vec![ErrPoint::exact(0.0, 1.0)],
        }];
        let err = loglog_chart(dir.join("bad"), "t", "x", "y", &bad).unwrap_err();
        assert!(format!("{err:#}").contains("positive"), "{err:#}");
        if !KEEP_PLOTS {
            std::fs::remove_dir_all(&dir).ok();
        }
    }
}
