//! Light sampling: emissive triangles chosen by power (area × luminance of Ke) and point
//! lights by power (4π × luminance of intensity), from one CDF.

use glam::Vec3;
use rayflow_scenes::Scene;

use crate::frame::{luminance, uniform_triangle};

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

pub struct LightSampler {
    lights: Vec<LightRef>,
    /// Inclusive prefix sums of power, normalised to end at 1.
    cdf: Vec<f32>,
    pmf: Vec<f32>,
    /// Selection probability of each emissive triangle (0 for the others), for MIS.
    tri_pmf: Vec<f32>,
    tri_area: Vec<f32>,
}

impl LightSampler {
    pub fn new(scene: &Scene) -> LightSampler {
        let g = &scene.geometry;
        let mut lights = Vec::new();
        let mut power = Vec::new();
        let mut tri_area = vec![0.0; g.triangles.len()];
        for (i, t) in g.triangles.iter().enumerate() {
            let m = &scene.materials[g.tri_material[i] as usize];
            if !m.is_emissive() {
                continue;
            }
            let [a, b, c] = [t[0], t[1], t[2]].map(|k| g.positions[k as usize]);
            let area = 0.5 * (b - a).cross(c - a).length();
            tri_area[i] = area;
            let p = area * luminance(m.ke);
            if p > 0.0 && p.is_finite() {
                lights.push(LightRef::Triangle(i as u32));
                power.push(p as f64);
            }
        }
        for (i, l) in scene.point_lights.iter().enumerate() {
            let p = 4.0 * std::f64::consts::PI * luminance(l.intensity) as f64;
            if p > 0.0 {
                lights.push(LightRef::Point(i as u32));
                power.push(p);
            }
        }
        let total: f64 = power.iter().sum();
        let mut cdf = Vec::with_capacity(power.len());
        let mut pmf = Vec::with_capacity(power.len());
        let mut acc = 0.0f64;
        for p in &power {
            acc += p;
            cdf.push((acc / total) as f32);
            pmf.push((p / total) as f32);
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        let mut tri_pmf = vec![0.0; g.triangles.len()];
        for (k, l) in lights.iter().enumerate() {
            if let LightRef::Triangle(t) = l {
                tri_pmf[*t as usize] = pmf[k];
            }
        }
        LightSampler {
            lights,
            cdf,
            pmf,
            tri_pmf,
            tri_area,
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

    /// Pick a light by power: (light, its probability).
    #[inline]
    pub fn select(&self, u: f32) -> Option<(LightRef, f32)> {
        if self.lights.is_empty() {
            return None;
        }
        let k = self
            .cdf
            .partition_point(|&c| c <= u)
            .min(self.lights.len() - 1);
        Some((self.lights[k], self.pmf[k]))
    }

    /// Solid-angle pdf with which light sampling would have produced a hit on emissive
    /// triangle `tri` at distance `dist` with cosine `cos_light` at the light.
    #[inline]
    pub fn pdf_triangle_hit(&self, tri: u32, dist: f32, cos_light: f32) -> f32 {
        let p = self.tri_pmf[tri as usize];
        let area = self.tri_area[tri as usize];
        if p == 0.0 || cos_light <= 0.0 || area <= 0.0 {
            return 0.0;
        }
        p * dist * dist / (cos_light * area)
    }

    /// Sample a light point as seen from `p`. Returns None where the light gives nothing
    /// (back of a one-sided emitter, zero distance).
    #[inline]
    pub fn sample(&self, scene: &Scene, p: Vec3, u_sel: f32, u: [f32; 2]) -> Option<LightSample> {
        let (light, pmf) = self.select(u_sel)?;
        match light {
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
        }
    }
}
