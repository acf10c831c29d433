//! The environment light: radiance along rays that leave the scene, a constant colour or an
//! equirectangular map (`rayflow_scenes::Environment`, whose module gives the direction ↔
//! map convention). A constant is sampled uniformly over the sphere; a map by luminance ×
//! solid angle through a [`Distribution2D`] over its texels (pbrt-v4's
//! `PiecewiseConstant2D`), whose density is constant over each texel in (u, v), so a
//! texel's radiance is looked up without filtering: the sampled density then follows the
//! radiance exactly. [`crate::lights::LightSampler`] picks it beside the other lights, and
//! environment.wgsl mirrors this file from the words [`EnvLight::gpu_words`] lays out.

use std::f32::consts::PI;

use glam::Vec3;
use rayflow_scenes::Environment;

use crate::frame::luminance;

/// The largest f32 below 1 (a remapped sample stays in [0, 1)).
const ONE_MINUS_EPSILON: f32 = 0.99999994;

/// A piecewise-constant density over [0, 1) in `n` equal cells, from non-negative values
/// (uniform where they are all zero).
#[derive(Clone, Debug)]
pub struct Distribution1D {
    /// Inclusive prefix sums, normalised to end at exactly 1.
    pub cdf: Vec<f32>,
}

impl Distribution1D {
    pub fn new(func: &[f32]) -> Distribution1D {
        let n = func.len().max(1);
        let total: f64 = func.iter().map(|&f| f as f64).sum();
        let mut acc = 0.0f64;
        let mut cdf: Vec<f32> = (0..n)
            .map(|i| {
                if total > 0.0 {
                    acc += func[i] as f64;
                    (acc / total) as f32
                } else {
                    (i + 1) as f32 / n as f32
                }
            })
            .collect();
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        Distribution1D { cdf }
    }

    pub fn len(&self) -> usize {
        self.cdf.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cdf.is_empty()
    }

    /// The probability of cell `k`: the difference of the CDF the sampling searches.
    #[inline]
    pub fn pmf(&self, k: usize) -> f32 {
        let lo = if k == 0 { 0.0 } else { self.cdf[k - 1] };
        self.cdf[k] - lo
    }

    /// The cell `u` falls in and where in it, in [0, 1).
    #[inline]
    pub fn sample(&self, u: f32) -> (usize, f32) {
        let k = self
            .cdf
            .partition_point(|&c| c <= u)
            .min(self.cdf.len() - 1);
        let lo = if k == 0 { 0.0 } else { self.cdf[k - 1] };
        let width = self.cdf[k] - lo;
        let du = if width > 0.0 { (u - lo) / width } else { 0.5 };
        (k, du.clamp(0.0, ONE_MINUS_EPSILON))
    }
}

/// A piecewise-constant density over [0, 1)² on a `width × height` grid: rows by their
/// sums (the marginal), then the column within the row (its conditional).
#[derive(Clone, Debug)]
pub struct Distribution2D {
    pub width: usize,
    pub height: usize,
    pub marginal: Distribution1D,
    pub conditional: Vec<Distribution1D>,
}

impl Distribution2D {
    /// From row-major non-negative values.
    pub fn new(func: &[f32], width: usize, height: usize) -> Distribution2D {
        assert_eq!(func.len(), width * height);
        let rows: Vec<&[f32]> = func.chunks(width).collect();
        let conditional: Vec<Distribution1D> =
            rows.iter().map(|r| Distribution1D::new(r)).collect();
        let sums: Vec<f32> = rows
            .iter()
            .map(|r| r.iter().map(|&f| f as f64).sum::<f64>() as f32)
            .collect();
        Distribution2D {
            width,
            height,
            marginal: Distribution1D::new(&sums),
            conditional,
        }
    }

    /// The density over [0, 1)² in cell (x, y).
    #[inline]
    pub fn pdf_cell(&self, x: usize, y: usize) -> f32 {
        self.marginal.pmf(y) * self.height as f32 * self.conditional[y].pmf(x) * self.width as f32
    }

    /// The cell of (u, v).
    #[inline]
    pub fn cell(&self, u: f32, v: f32) -> (usize, usize) {
        let x = ((u * self.width as f32) as usize).min(self.width - 1);
        let y = ((v * self.height as f32) as usize).min(self.height - 1);
        (x, y)
    }

    /// The density at (u, v).
    pub fn pdf(&self, u: f32, v: f32) -> f32 {
        let (x, y) = self.cell(u, v);
        self.pdf_cell(x, y)
    }

    /// A point (u, v) drawn with [`pdf`](Self::pdf), its cell and that density.
    #[inline]
    pub fn sample(&self, u: [f32; 2]) -> ([f32; 2], (usize, usize), f32) {
        let (y, dv) = self.marginal.sample(u[0]);
        let (x, du) = self.conditional[y].sample(u[1]);
        let uv = [
            (x as f32 + du) / self.width as f32,
            (y as f32 + dv) / self.height as f32,
        ];
        (uv, (x, y), self.pdf_cell(x, y))
    }
}

struct EnvTable {
    width: usize,
    height: usize,
    texels: Vec<Vec3>,
    dist: Distribution2D,
}

/// A sample of the environment: direction, radiance, solid-angle pdf (without the
/// light selection's probability).
#[derive(Clone, Copy, Debug)]
pub struct EnvSample {
    pub wi: Vec3,
    pub radiance: Vec3,
    pub pdf: f32,
}

/// The environment as the kernels evaluate and sample it.
pub struct EnvLight {
    /// The constant radiance, or the map's scale.
    scale: Vec3,
    map: Option<EnvTable>,
    cos_r: f32,
    sin_r: f32,
}

/// `EnvLight::kind_code`: what GpuScene::env_kind holds.
pub const ENV_NONE: u32 = 0;
pub const ENV_CONSTANT: u32 = 1;
pub const ENV_MAP: u32 = 2;

impl EnvLight {
    pub fn new(env: &Environment) -> EnvLight {
        let map = env.map.as_ref().map(|m| {
            let (w, h) = (m.width as usize, m.height as usize);
            let func: Vec<f32> = (0..w * h)
                .map(|i| {
                    let y = i / w;
                    let sin_theta = (PI * (y as f32 + 0.5) / h as f32).sin();
                    luminance(m.texels[i]) * sin_theta
                })
                .collect();
            EnvTable {
                width: w,
                height: h,
                texels: m.texels.clone(),
                dist: Distribution2D::new(&func, w, h),
            }
        });
        let r = env.rotation_deg.to_radians();
        EnvLight {
            scale: env.radiance,
            map,
            cos_r: r.cos(),
            sin_r: r.sin(),
        }
    }

    pub fn kind_code(&self) -> u32 {
        if self.map.is_some() {
            ENV_MAP
        } else {
            ENV_CONSTANT
        }
    }

    pub fn scale(&self) -> Vec3 {
        self.scale
    }

    pub fn rotation(&self) -> (f32, f32) {
        (self.cos_r, self.sin_r)
    }

    /// The map's size, (0, 0) for a constant.
    pub fn map_size(&self) -> (u32, u32) {
        self.map
            .as_ref()
            .map_or((0, 0), |m| (m.width as u32, m.height as u32))
    }

    /// World direction into the environment's frame (turned by −rotation about +y).
    #[inline]
    fn to_local(&self, d: Vec3) -> Vec3 {
        Vec3::new(
            self.cos_r * d.x - self.sin_r * d.z,
            d.y,
            self.sin_r * d.x + self.cos_r * d.z,
        )
    }

    #[inline]
    fn to_world(&self, l: Vec3) -> Vec3 {
        Vec3::new(
            self.cos_r * l.x + self.sin_r * l.z,
            l.y,
            -self.sin_r * l.x + self.cos_r * l.z,
        )
    }

    /// (u, v) of a unit direction in the environment's frame.
    #[inline]
    fn uv(l: Vec3) -> (f32, f32) {
        let mut u = l.x.atan2(-l.z) * (0.5 / PI);
        if u < 0.0 {
            u += 1.0;
        }
        let v = l.y.clamp(-1.0, 1.0).acos() * (1.0 / PI);
        (u.min(ONE_MINUS_EPSILON), v.min(ONE_MINUS_EPSILON))
    }

    /// Radiance arriving along −`d` from direction `d` (unit).
    #[inline]
    pub fn eval(&self, d: Vec3) -> Vec3 {
        match &self.map {
            None => self.scale,
            Some(m) => {
                let (u, v) = Self::uv(self.to_local(d));
                let (x, y) = m.dist.cell(u, v);
                self.scale * m.texels[y * m.width + x]
            }
        }
    }

    /// The solid-angle density with which [`sample`](Self::sample) draws `d`.
    #[inline]
    pub fn pdf(&self, d: Vec3) -> f32 {
        match &self.map {
            None => 1.0 / (4.0 * PI),
            Some(m) => {
                let l = self.to_local(d);
                let sin_theta = (1.0 - l.y * l.y).max(0.0).sqrt();
                if sin_theta == 0.0 {
                    return 0.0;
                }
                let (u, v) = Self::uv(l);
                m.dist.pdf(u, v) / (2.0 * PI * PI * sin_theta)
            }
        }
    }

    /// A direction drawn by radiance (a map) or uniformly (a constant).
    #[inline]
    pub fn sample(&self, u: [f32; 2]) -> Option<EnvSample> {
        match &self.map {
            None => {
                let z = 1.0 - 2.0 * u[0];
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = 2.0 * PI * u[1];
                Some(EnvSample {
                    wi: Vec3::new(r * phi.cos(), z, r * phi.sin()),
                    radiance: self.scale,
                    pdf: 1.0 / (4.0 * PI),
                })
            }
            Some(m) => {
                let (uv, (x, y), pdf_uv) = m.dist.sample(u);
                let theta = PI * uv[1];
                let phi = 2.0 * PI * uv[0];
                let sin_theta = theta.sin();
                if pdf_uv == 0.0 || sin_theta <= 0.0 {
                    return None;
                }
                let l = Vec3::new(sin_theta * phi.sin(), theta.cos(), -sin_theta * phi.cos());
                Some(EnvSample {
                    wi: self.to_world(l),
                    radiance: self.scale * m.texels[y * m.width + x],
                    pdf: pdf_uv / (2.0 * PI * PI * sin_theta),
                })
            }
        }
    }

    /// The map as environment.wgsl reads it after `GpuScene::env_base`: per texel (row-major)
    /// its RGB and its row's inclusive CDF at it, then the marginal CDF four rows a word.
    /// Empty for a constant.
    pub fn gpu_words(&self) -> Vec<[u32; 4]> {
        let Some(m) = &self.map else {
            return Vec::new();
        };
        let mut words = Vec::with_capacity(m.width * m.height + m.height.div_ceil(4));
        for y in 0..m.height {
            for x in 0..m.width {
                let t = m.texels[y * m.width + x];
                words.push([
                    t.x.to_bits(),
                    t.y.to_bits(),
                    t.z.to_bits(),
                    m.dist.conditional[y].cdf[x].to_bits(),
                ]);
            }
        }
        for rows in m.dist.marginal.cdf.chunks(4) {
            let mut w = [0u32; 4];
            for (k, c) in rows.iter().enumerate() {
                w[k] = c.to_bits();
            }
            words.push(w);
        }
        words
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayflow_scenes::EnvMap;

    /// A small deterministic generator (splitmix64).
    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f32 {
            self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
            ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    fn test_map() -> Environment {
        let (w, h) = (16u32, 8u32);
        let texels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                // A bright spot, a dim sky and one black column.
                if x == 3 {
                    Vec3::ZERO
                } else if (x, y) == (10, 2) {
                    Vec3::new(200.0, 150.0, 100.0)
                } else {
                    Vec3::new(0.2 + 0.05 * y as f32, 0.3, 0.4 + 0.01 * x as f32)
                }
            })
            .collect();
        Environment {
            radiance: Vec3::new(1.0, 0.5, 2.0),
            map: Some(EnvMap {
                width: w,
                height: h,
                texels,
                source: "test".into(),
            }),
            rotation_deg: 40.0,
        }
    }

    /// The 2D distribution's density integrates to 1 over the unit square, and the cells
    /// are drawn with the probability it gives them (chi-square over the cells).
    #[test]
    fn distribution_2d_integrates_to_one_and_samples_its_pdf() {
        let (w, h) = (12, 7);
        let mut rng = Rng(7);
        let func: Vec<f32> = (0..w * h)
            .map(|i| if i % 5 == 0 { 0.0 } else { rng.unit() * 3.0 })
            .collect();
        let d = Distribution2D::new(&func, w, h);
        let integral: f64 = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| d.pdf_cell(x, y) as f64 / (w * h) as f64)
            .sum();
        assert!((integral - 1.0).abs() < 1e-5, "integral {integral}");
        // The density is proportional to func.
        let total: f64 = func.iter().map(|&f| f as f64).sum();
        for (i, &f) in func.iter().enumerate() {
            let want = f as f64 / total * (w * h) as f64;
            let got = d.pdf_cell(i % w, i / w) as f64;
            assert!(
                (got - want).abs() <= 1e-4 * want.max(1.0),
                "cell {i}: {got} vs {want}"
            );
        }
        let n = 200_000;
        let mut counts = vec![0u32; w * h];
        let mut off_cell = 0;
        for _ in 0..n {
            let (uv, (x, y), pdf) = d.sample([rng.unit(), rng.unit()]);
            // A point at a cell's far edge may round onto the next cell's.
            off_cell += (d.cell(uv[0], uv[1]) != (x, y)) as u32;
            assert!(pdf > 0.0);
            counts[y * w + x] += 1;
        }
        assert!(
            off_cell <= n / 1000,
            "{off_cell} points outside their cells"
        );
        let mut chi2 = 0.0;
        let mut dof = 0;
        for (i, &c) in counts.iter().enumerate() {
            let expect = n as f64 * d.pdf_cell(i % w, i / w) as f64 / (w * h) as f64;
            if expect == 0.0 {
                assert_eq!(c, 0, "cell {i} of zero density drawn");
                continue;
            }
            chi2 += (c as f64 - expect).powi(2) / expect;
            dof += 1;
        }
        // 67 degrees of freedom: the 99.99th percentile of chi-square is below 125.
        assert!(chi2 < 125.0, "chi-square {chi2:.1} over {dof} cells");
    }

    /// The map's solid-angle pdf integrates to 1 over the sphere, sampling matches it
    /// (the estimator E[f/pdf] of ∫ L·cosθ-free luminance equals the quadrature), and
    /// sample/pdf/eval agree on every drawn direction.
    #[test]
    fn environment_map_pdf_integrates_to_one_and_matches_its_samples() {
        let env = EnvLight::new(&test_map());
        // Quadrature over (θ, φ) on a fine grid.
        let (nt, np) = (400, 800);
        let mut integral = 0.0f64;
        let mut lum_integral = 0.0f64;
        for i in 0..nt {
            let theta = PI * (i as f32 + 0.5) / nt as f32;
            for j in 0..np {
                let phi = 2.0 * PI * (j as f32 + 0.5) / np as f32;
                let d = Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.cos(),
                    theta.sin() * phi.sin(),
                );
                let dw = (PI / nt as f32) * (2.0 * PI / np as f32) * theta.sin();
                integral += (env.pdf(d) * dw) as f64;
                lum_integral += (luminance(env.eval(d)) * dw) as f64;
            }
        }
        assert!((integral - 1.0).abs() < 5e-3, "pdf integral {integral}");
        let mut rng = Rng(11);
        let n = 100_000;
        let mut est = 0.0f64;
        let mut off_cell = 0;
        for _ in 0..n {
            let s = env.sample([rng.unit(), rng.unit()]).expect("a sample");
            assert!((s.wi.length() - 1.0).abs() < 1e-5);
            // A direction on a texel's edge may round into its neighbour.
            if env.eval(s.wi) != s.radiance || (env.pdf(s.wi) - s.pdf).abs() > 1e-3 * s.pdf {
                off_cell += 1;
            }
            est += (luminance(s.radiance) / s.pdf) as f64;
        }
        est /= n as f64;
        assert!(
            off_cell <= n / 1000,
            "{off_cell} samples disagree with eval/pdf"
        );
        assert!(
            (est - lum_integral).abs() < 0.01 * lum_integral,
            "sampled {est} vs quadrature {lum_integral}"
        );
    }

    #[test]
    fn constant_environment_is_uniform() {
        let env = EnvLight::new(&Environment::constant(Vec3::splat(2.0)));
        let mut rng = Rng(3);
        let mut mean_y = 0.0;
        for _ in 0..10_000 {
            let s = env.sample([rng.unit(), rng.unit()]).unwrap();
            assert!((s.wi.length() - 1.0).abs() < 1e-5);
            assert_eq!(s.radiance, Vec3::splat(2.0));
            assert_eq!(env.pdf(s.wi), s.pdf);
            mean_y += s.wi.y / 10_000.0;
        }
        assert!(mean_y.abs() < 0.03, "mean y {mean_y}");
    }
}
