//! Light sampling: emissive triangles (power: area × luminance of Ke) and point lights
//! (power: 4π × luminance of intensity), picked by `lights.sampler`: `power` from one CDF,
//! `bvh` by importance at the shading point and its normal from a light BVH
//! ([`crate::light_bvh`]).
//! An environment ([`crate::environment`]) is picked first, with probability 1/2 beside
//! other lights and 1 alone (pbrt-v4's BVH light sampler gives its infinite lights the same
//! share), the other lights by their sampler in the rest; a scene without an environment
//! draws exactly as before.
//! The GPU table (kernels/src/gpu/upload.rs) is encoded from this sampler, and
//! lights.wgsl mirrors the selection.

use crate::config::LightSamplerKind;
use glam::Vec3;
use rayflow_scenes::Scene;

use crate::environment::EnvLight;
use crate::frame::{luminance, uniform_triangle};
use crate::light_bvh::{LightBounds, LightBvh};
use crate::texture::{emission_proxy, hit_emission, NO_FOOTPRINT};
#[derive(Clone, Copy, Debug)]
pub enum LightRef {
    /// Index into the scene's triangles.
    Triangle(u32),
    /// Index into the scene's point lights.
    Point(u32),
}

/// One light sample seen from a shading point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction from the shading point to the light point.
    pub wi: Vec3,
    pub dist: f32,
    /// Emitted radiance (area lights) or intensity / dist² (point lights).
    pub radiance: Vec3,
    /// Solid-angle pdf including the selection probability; 0 for a delta light.
    pub pdf: f32,
    /// The light point (for the shadow ray's far end).
    pub point: Vec3,
    pub light_normal: Vec3,
    pub delta: bool,
}

/// `tri_light` of a triangle that is no light.
pub const NOT_A_LIGHT: u32 = u32::MAX;

pub struct LightSampler {
    kind: LightSamplerKind,
    lights: Vec<LightRef>,
    /// Inclusive prefix sums of power, normalised to end at 1.
    cdf: Vec<f32>,
    /// Selection probability of each light by power.
    pmf: Vec<f32>,
    /// Per scene triangle: its index in `lights`, or [`NOT_A_LIGHT`] (for MIS).
    tri_light: Vec<u32>,
    /// Per scene triangle: its area (emissive triangles only).
    tri_area: Vec<f32>,
    /// The light BVH over `lights` (same order), with `bvh` only.
    bvh: Option<LightBvh>,
    /// The scene's environment, if it emits.
    env: Option<EnvLight>,
    /// The probability of picking the environment (0 without one).
    p_env: f32,
}

/// The largest f32 below 1.
const ONE_MINUS_EPSILON: f32 = 0.99999994;

impl LightSampler {
    /// The `power` sampler.
    pub fn new(scene: &Scene) -> LightSampler {
        Self::with_kind(scene, LightSamplerKind::Power)
    }

    pub fn with_kind(scene: &Scene, kind: LightSamplerKind) -> LightSampler {
        let g = &scene.geometry;
        let mut lights = Vec::new();
        let mut power = Vec::new();
        let mut bounds = Vec::new();
        let mut tri_area = vec![0.0; g.triangles.len()];
        let mut tri_light = vec![NOT_A_LIGHT; g.triangles.len()];
        for (i, t) in g.triangles.iter().enumerate() {
            let m = &scene.materials[g.tri_material[i] as usize];
            if !m.is_emissive() {
                continue;
            }
            let verts = [t[0], t[1], t[2]].map(|k| g.positions[k as usize]);
            let [a, b, c] = verts;
            let cross = (b - a).cross(c - a);
            let area = 0.5 * cross.length();
            tri_area[i] = area;
            // A textured emitter's power proxy takes the texture's mean over the triangle;
            // the sample's radiance is the texture at its point, so any proxy is unbiased.
            let p = area * luminance(emission_proxy(scene, m, i as u32));
            // Zero-area (and overflowing) triangles emit nothing and are no lights.
            if p > 0.0 && p.is_finite() {
                tri_light[i] = lights.len() as u32;
                lights.push(LightRef::Triangle(i as u32));
                power.push(p as f64);
                bounds.push(LightBounds::triangle(verts, cross.normalize(), p));
            }
        }
        for (i, l) in scene.point_lights.iter().enumerate() {
            let p = 4.0 * std::f64::consts::PI * luminance(l.intensity) as f64;
            if p > 0.0 && p.is_finite() {
                lights.push(LightRef::Point(i as u32));
                power.push(p);
                bounds.push(LightBounds::point(l.position, p as f32));
            }
        }
        let (cdf, pmf) = power_cdf(&power);
        let bvh = match kind {
            LightSamplerKind::Power => None,
            LightSamplerKind::Bvh => Some(LightBvh::build(&bounds)),
        };
        let env = scene
            .environment
            .as_ref()
            .filter(|e| !e.is_black())
            .map(EnvLight::new);
        let p_env = match (&env, lights.is_empty()) {
            (None, _) => 0.0,
            (Some(_), true) => 1.0,
            (Some(_), false) => 0.5,
        };
        LightSampler {
            kind,
            lights,
            cdf,
            pmf,
            tri_light,
            tri_area,
            bvh,
            env,
            p_env,
        }
    }

    pub fn kind(&self) -> LightSamplerKind {
        self.kind
    }

    /// The environment light, where the scene has one that emits.
    pub fn environment(&self) -> Option<&EnvLight> {
        self.env.as_ref()
    }

    /// The probability that a light sample picks the environment.
    pub fn environment_pmf(&self) -> f32 {
        self.p_env
    }

    /// The solid-angle pdf with which light sampling draws direction `d` of the environment
    /// (its selection probability included); 0 without one.
    #[inline]
    pub fn pdf_environment(&self, d: Vec3) -> f32 {
        match &self.env {
            Some(e) => self.p_env * e.pdf(d),
            None => 0.0,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.lights.is_empty()
    }

    pub fn len(&self) -> usize {
        self.lights.len()
    }

    pub fn has_area_lights(&self) -> bool {
        self.lights
            .iter()
            .any(|l| matches!(l, LightRef::Triangle(_)))
    }

    /// The lights, in selection order (index = light index).
    pub fn lights(&self) -> &[LightRef] {
        &self.lights
    }

    /// The power CDF and pmf per light.
    pub fn power_cdf(&self) -> (&[f32], &[f32]) {
        (&self.cdf, &self.pmf)
    }

    /// Per scene triangle: its light index or [`NOT_A_LIGHT`], and its area.
    pub fn triangle_tables(&self) -> (&[u32], &[f32]) {
        (&self.tri_light, &self.tri_area)
    }

    /// The light BVH (`bvh` sampler only).
    pub fn bvh(&self) -> Option<&LightBvh> {
        self.bvh.as_ref()
    }

    /// Pick a light for a sample at `p` with receiver normal `n` (unit, or zero for none;
    /// `bvh` only, the power CDF ignores it): (light index, its probability). None where
    /// there is no light, or (`bvh`) none can reach `p`.
    #[inline]
    pub fn select(&self, p: Vec3, n: Vec3, u: f32) -> Option<(u32, f32)> {
        if self.lights.is_empty() {
            return None;
        }
        if let Some(bvh) = &self.bvh {
            return bvh.select(p, n, u);
        }
        let k = self
            .cdf
            .partition_point(|&c| c <= u)
            .min(self.lights.len() - 1);
        Some((k as u32, self.pmf[k]))
    }

    /// The probability with which [`select`](Self::select) picks light `k` at `p` with
    /// normal `n`.
    #[inline]
    pub fn selection_pmf(&self, p: Vec3, n: Vec3, k: u32) -> f32 {
        match &self.bvh {
            Some(bvh) => bvh.pmf(p, n, k),
            None => self.pmf.get(k as usize).copied().unwrap_or(0.0),
        }
    }

    /// Solid-angle pdf with which light sampling at `from` (normal `n`, as selection saw
    /// it there) would have produced a hit on emissive triangle `tri` at distance `dist`
    /// with cosine `cos_light` at the light.
    #[inline]
    pub fn pdf_triangle_hit(
        &self,
        from: Vec3,
        n: Vec3,
        tri: u32,
        dist: f32,
        cos_light: f32,
    ) -> f32 {
        let k = self.tri_light[tri as usize];
        let area = self.tri_area[tri as usize];
        if k == NOT_A_LIGHT || cos_light <= 0.0 || area <= 0.0 {
            return 0.0;
        }
        let mut p = self.selection_pmf(from, n, k);
        if p == 0.0 {
            return 0.0;
        }
        if self.env.is_some() {
            p *= 1.0 - self.p_env;
        }
        p * dist * dist / (cos_light * area)
    }

    /// Sample a light point as seen from `p` with receiver normal `n` (for selection; zero
    /// for none). Returns None where the light gives nothing (back of a one-sided emitter,
    /// zero distance). An environment sample has `dist` infinite (its `point` is one unit
    /// along `wi`).
    #[inline]
    pub fn sample(
        &self,
        scene: &Scene,
        p: Vec3,
        n: Vec3,
        u_sel: f32,
        u: [f32; 2],
    ) -> Option<LightSample> {
        let mut u_sel = u_sel;
        if let Some(env) = &self.env {
            if u_sel < self.p_env {
                let s = env.sample(u)?;
                return Some(LightSample {
                    wi: s.wi,
                    dist: f32::INFINITY,
                    radiance: s.radiance,
                    pdf: self.p_env * s.pdf,
                    point: p + s.wi,
                    light_normal: -s.wi,
                    delta: false,
                });
            }
            u_sel = ((u_sel - self.p_env) / (1.0 - self.p_env)).min(ONE_MINUS_EPSILON);
        }
        let (k, mut pmf) = self.select(p, n, u_sel)?;
        if self.env.is_some() {
            pmf *= 1.0 - self.p_env;
        }
        match self.lights[k as usize] {
            LightRef::Triangle(t) => {
                let g = &scene.geometry;
                let tri = g.triangles[t as usize];
                let [a, b, c] = [tri[0], tri[1], tri[2]].map(|k| g.positions[k as usize]);
                let (b0, b1) = uniform_triangle(u);
                let q = a * b0 + b * b1 + c * (1.0 - b0 - b1);
                let cross = (b - a).cross(c - a);
                let area = 0.5 * cross.length();
                let n = cross.normalize();
                let d = q - p;
                let dist2 = d.length_squared();
                if dist2 <= 0.0 || area <= 0.0 {
                    return None;
                }
                let dist = dist2.sqrt();
                let wi = d / dist;
                // One-sided emitter: front face (counter-clockwise) only.
                let cos_l = -wi.dot(n);
                if cos_l <= 0.0 {
                    return None;
                }
                // q's barycentrics as the hit's (b, c weights): the emission texture there.
                let bary = glam::Vec2::new(b1, 1.0 - b0 - b1);
                let ke = hit_emission(scene, g.tri_material[t as usize], t, bary, NO_FOOTPRINT);
                Some(LightSample {
                    wi,
                    dist,
                    radiance: ke,
                    pdf: pmf * dist2 / (cos_l * area),
                    point: q,
                    light_normal: n,
                    delta: false,
                })
            }
            LightRef::Point(i) => {
                let l = &scene.point_lights[i as usize];
                let d = l.position - p;
                let dist2 = d.length_squared();
                if dist2 <= 0.0 {
                    return None;
                }
                let dist = dist2.sqrt();
                Some(LightSample {
                    wi: d / dist,
                    dist,
                    radiance: l.intensity / (dist2 * pmf),
                    pdf: 0.0,
                    point: l.position,
                    light_normal: -d / dist,
                    delta: true,
                })
            }
        }
    }
}

/// Inclusive prefix sums of `power` normalised to end at exactly 1 (f64 sums, f32
/// results), and each light's share.
fn power_cdf(power: &[f64]) -> (Vec<f32>, Vec<f32>) {
    let total: f64 = power.iter().sum();
    let mut acc = 0.0f64;
    let mut cdf = Vec::with_capacity(power.len());
    let mut pmf = Vec::with_capacity(power.len());
    for p in power {
        acc += p;
        cdf.push((acc / total) as f32);
        pmf.push((p / total) as f32);
    }
    if let Some(last) = cdf.last_mut() {
        *last = 1.0;
    }
    (cdf, pmf)
}
