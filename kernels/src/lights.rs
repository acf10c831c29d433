//! Light sampling: emissive triangles (power: area × luminance of Ke), point lights
//! (power: 4π × luminance of intensity), spot lights (power: the intensity times the
//! falloff's integral over the sphere, 2π((1 − cos inner) + (cos inner − cos outer)/3)) and
//! directional lights (power: irradiance × π r², r the radius of the scene's bounding
//! sphere), picked by `lights.sampler`: `power` from one CDF, `bvh` by importance at the
//! shading point and its normal from a light BVH ([`crate::light_bvh`]). A directional
//! light has no position, so the BVH holds the other lights and the directional ones are
//! picked apart, uniformly, with probability n_dir / (n_dir + 1) (n_dir / n_dir without
//! other lights), as pbrt-v4's `BVHLightSampler` picks its infinite lights.
//! Point, spot and directional lights are delta lights: only light sampling reaches them,
//! so they carry no MIS weight.
//! An environment ([`crate::environment`]) is picked first, with probability 1/2 beside
//! other lights and 1 alone (pbrt-v4's BVH light sampler gives its infinite lights the same
//! share), the other lights by their sampler in the rest; a scene without an environment
//! draws exactly as before.
//! The GPU table (kernels/src/gpu/upload.rs) is encoded from this sampler, and
//! lights.wgsl mirrors the selection.

use crate::config::LightSamplerKind;
use glam::Vec3;
use rayflow_scenes::{spot_falloff, Scene};

use crate::environment::EnvLight;
use crate::frame::{luminance, uniform_triangle};
use crate::light_bvh::{LightBounds, LightBvh};
#[derive(Clone, Copy, Debug)]
pub enum LightRef {
    /// Index into the scene's triangles.
    Triangle(u32),
    /// Index into the scene's point lights.
    Point(u32),
    /// Index into the scene's spot lights.
    Spot(u32),
    /// Index into the scene's directional lights.
    Directional(u32),
}

/// One light sample seen from a shading point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction from the shading point to the light point.
    pub wi: Vec3,
    pub dist: f32,
    /// Emitted radiance (area lights), intensity × falloff / dist² (point and spot lights) or
    /// irradiance (directional lights); delta lights' divided by the selection probability.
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
    /// The directional lights are `lights[first_directional..]`.
    first_directional: u32,
    /// `bvh` only: the probability of picking one of the directional lights, which the BVH
    /// does not hold (0 without them).
    p_directional: f32,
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
            let p = area * luminance(m.ke);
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
        for (i, l) in scene.spot_lights.iter().enumerate() {
            let p = spot_power(l.inner_angle, l.outer_angle) * luminance(l.intensity) as f64;
            if p > 0.0 && p.is_finite() {
                lights.push(LightRef::Spot(i as u32));
                power.push(p);
                bounds.push(LightBounds::spot(
                    l.position,
                    l.direction,
                    l.inner_angle,
                    l.outer_angle,
                    p as f32,
                ));
            }
        }
        let first_directional = lights.len() as u32;
        if !scene.directional_lights.is_empty() {
            let r = scene_radius(scene) as f64;
            let disc = std::f64::consts::PI * r * r;
            for (i, l) in scene.directional_lights.iter().enumerate() {
                let p = disc * luminance(l.irradiance) as f64;
                if p > 0.0 && p.is_finite() {
                    lights.push(LightRef::Directional(i as u32));
                    power.push(p);
                }
            }
        }
        let num_directional = lights.len() as u32 - first_directional;
        let (cdf, pmf) = power_cdf(&power);
        let bvh = match kind {
            LightSamplerKind::Power => None,
            LightSamplerKind::Bvh => Some(LightBvh::build(&bounds)),
        };
        let p_directional = match (kind, num_directional, first_directional) {
            (LightSamplerKind::Power, _, _) | (_, 0, _) => 0.0,
            (_, _, 0) => 1.0,
            (_, n, _) => n as f32 / (n + 1) as f32,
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
            first_directional,
            p_directional,
        }
    }

    /// The lights' indices of the directional lights (`first..len`), and (`bvh` only) the
    /// probability of picking one of them (0 for `power`, whose CDF holds them).
    pub fn directional(&self) -> (u32, f32) {
        (self.first_directional, self.p_directional)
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
            if self.p_directional == 0.0 {
                return bvh.select(p, n, u);
            }
            let p_dir = self.p_directional;
            if u < p_dir {
                let count = self.lights.len() as u32 - self.first_directional;
                let k = ((u / p_dir * count as f32) as u32).min(count - 1);
                return Some((self.first_directional + k, p_dir / count as f32));
            }
            let u = ((u - p_dir) / (1.0 - p_dir)).min(ONE_MINUS_EPSILON);
            let (k, pmf) = bvh.select(p, n, u)?;
            return Some((k, pmf * (1.0 - p_dir)));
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
            Some(_) if k >= self.lights.len() as u32 => 0.0,
            Some(_) if k >= self.first_directional => {
                self.p_directional / (self.lights.len() as u32 - self.first_directional) as f32
            }
            Some(bvh) if self.p_directional == 0.0 => bvh.pmf(p, n, k),
            Some(bvh) => bvh.pmf(p, n, k) * (1.0 - self.p_directional),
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
                let ke = scene.materials[g.tri_material[t as usize] as usize].ke;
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
            LightRef::Spot(i) => {
                let l = &scene.spot_lights[i as usize];
                let d = l.position - p;
                let dist2 = d.length_squared();
                if dist2 <= 0.0 {
                    return None;
                }
                let dist = dist2.sqrt();
                let wi = d / dist;
                // The cosine between the axis and the direction from the light to p.
                let cos_theta = -dot3(wi, l.direction);
                let falloff = spot_falloff(cos_theta, l.outer_angle.cos(), l.inner_angle.cos());
                if falloff <= 0.0 {
                    return None;
                }
                Some(LightSample {
                    wi,
                    dist,
                    radiance: l.intensity * (falloff / (dist2 * pmf)),
                    pdf: 0.0,
                    point: l.position,
                    light_normal: -wi,
                    delta: true,
                })
            }
            LightRef::Directional(i) => {
                let l = &scene.directional_lights[i as usize];
                // Beyond everything, as the environment is: the shadow ray is unbounded.
                let wi = -l.direction;
                Some(LightSample {
                    wi,
                    dist: f32::INFINITY,
                    radiance: l.irradiance / pmf,
                    pdf: 0.0,
                    point: p + wi,
                    light_normal: l.direction,
                    delta: true,
                })
            }
        }
    }
}

/// The integral of a spot light's falloff over the sphere (its power per unit axial
/// intensity): 2π(1 − cos inner) inside the inner cone plus 2π(cos inner − cos outer)/3 for
/// the squared linear ramp in cos θ between the cones.
pub fn spot_power(inner: f32, outer: f32) -> f64 {
    let (ci, co) = ((inner as f64).cos(), (outer as f64).cos());
    2.0 * std::f64::consts::PI * ((1.0 - ci) + (ci - co) / 3.0)
}

/// The radius of the scene's bounding sphere (half the diagonal of its triangles' box): a
/// directional light's power is its irradiance over the disc it crosses.
pub fn scene_radius(scene: &Scene) -> f32 {
    match scene.geometry.bounds() {
        Some((lo, hi)) => 0.5 * (hi - lo).length(),
        None => 0.0,
    }
}

/// x·x + y·y + z·z in the order WGSL's dot3 uses (frame.wgsl), so that the CPU and the GPU
/// put the same points inside a spot light's cone.
#[inline]
fn dot3(a: Vec3, b: Vec3) -> f32 {
    a.x * b.x + a.y * b.y + a.z * b.z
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
