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
use crate::texture::{emission_proxy, hit_emission, NO_FOOTPRINT};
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

#[cfg(test)]
mod tests {
    use super::*;
    use rayflow_scenes::{Camera, DirectionalLight, Geometry, PointLight, SpotLight};

    fn scene_with(
        points: Vec<PointLight>,
        spots: Vec<SpotLight>,
        dirs: Vec<DirectionalLight>,
    ) -> Scene {
        // One triangle, no emitter: the scene's bounds for the directional lights' power.
        let geometry = Geometry::from_mesh(
            vec![
                Vec3::new(-1.0, 0.0, -1.0),
                Vec3::new(1.0, 0.0, -1.0),
                Vec3::Z,
            ],
            Vec::new(),
            vec![[0, 1, 2]],
            0,
            0,
        );
        Scene {
            name: "lights".into(),
            camera: Camera::look_at(Vec3::new(0.0, 1.0, 5.0), Vec3::ZERO, Vec3::Y, 40.0),
            width: 8,
            height: 8,
            geometry,
            materials: vec![rayflow_scenes::Material::default_grey()],
            objects: Vec::new(),
            point_lights: points,
            spot_lights: spots,
            directional_lights: dirs,
            textures: Vec::new(),
            environment: None,
            warnings: Vec::new(),
        }
    }

    /// glTF's falloff in f64: clamp((cos θ − cos outer) / (cos inner − cos outer), 0, 1)².
    fn falloff_f64(cos_theta: f64, inner: f64, outer: f64) -> f64 {
        let (ci, co) = (inner.cos(), outer.cos());
        if cos_theta >= ci {
            return 1.0;
        }
        let t = ((cos_theta - co) / (ci - co)).clamp(0.0, 1.0);
        t * t
    }

    /// The irradiance a spot light 2 above the plane y = 0, shining straight down, gives
    /// points at angles θ from its axis: I · falloff(θ) · cos θ / d², with the falloff
    /// smooth between 20° and 40° (both samplers).
    #[test]
    fn spot_irradiance_on_a_plane_follows_the_smooth_falloff() {
        let (h, inner, outer) = (2.0f64, 20f64.to_radians(), 40f64.to_radians());
        let intensity = Vec3::new(3.0, 2.0, 1.0);
        let spot = SpotLight {
            position: Vec3::new(0.0, h as f32, 0.0),
            direction: -Vec3::Y,
            intensity,
            inner_angle: inner as f32,
            outer_angle: outer as f32,
        };
        for kind in [LightSamplerKind::Power, LightSamplerKind::Bvh] {
            let scene = scene_with(Vec::new(), vec![spot], Vec::new());
            let lights = LightSampler::with_kind(&scene, kind);
            assert_eq!(lights.len(), 1);
            let mut lit = 0;
            for deg in [
                0.0, 10.0, 19.0, 22.0, 25.0, 30.0, 35.0, 38.0, 39.5, 41.0, 60.0,
            ] {
                let theta = f64::to_radians(deg);
                let r = h * theta.tan();
                let x = Vec3::new((r * 0.6) as f32, 0.0, (r * 0.8) as f32);
                let d2 = h * h + r * r;
                let cos = h / d2.sqrt();
                let want = falloff_f64(cos, inner, outer) * cos / d2;
                let got = lights.sample(&scene, x, Vec3::Y, 0.5, [0.3, 0.7]);
                if want == 0.0 {
                    assert!(got.is_none(), "{kind:?}, {deg}°: lit beyond the outer cone");
                    continue;
                }
                let ls = got.unwrap_or_else(|| panic!("{kind:?}, {deg}°: no sample"));
                assert!(ls.delta && ls.pdf == 0.0);
                let e = ls.radiance * ls.wi.dot(Vec3::Y);
                // f32 rounding, and near the outer cone the rounding of cos θ (a few 1e-8)
                // relative to cos θ − cos outer, which the square doubles.
                let tol = 2e-5 + 4e-7 / (cos - outer.cos()).max(1e-3);
                for c in 0..3 {
                    let want_c = want * intensity[c] as f64;
                    let rel = (e[c] as f64 - want_c).abs() / want_c;
                    assert!(
                        rel < tol,
                        "{kind:?}, {deg}°, channel {c}: irradiance {} against {want_c} (rel {rel:.1e})",
                        e[c]
                    );
                }
                lit += 1;
            }
            assert_eq!(lit, 9);
        }
    }

    /// The falloff's mid-ramp value (cos θ half-way between the cones' cosines) is 1/4, and
    /// a hard cone (inner = outer) is the step.
    #[test]
    fn spot_falloff_is_the_square_of_a_ramp_in_cos_and_a_step_for_a_hard_cone() {
        let (co, ci) = (40f32.to_radians().cos(), 20f32.to_radians().cos());
        assert!((spot_falloff(0.5 * (co + ci), co, ci) - 0.25).abs() < 1e-5);
        assert_eq!(spot_falloff(co, co, ci), 0.0);
        assert_eq!(spot_falloff(ci, co, ci), 1.0);
        let c = 30f32.to_radians().cos();
        assert_eq!(spot_falloff(c + 1e-6, c, c), 1.0);
        assert_eq!(spot_falloff(c, c, c), 0.0);
    }

    /// spot_power is the falloff's integral over the sphere (midpoint rule in cos θ).
    #[test]
    fn spot_power_is_the_falloffs_integral() {
        for (inner, outer) in [(0.0f64, 45.0f64), (20.0, 40.0), (30.0, 30.0), (10.0, 90.0)] {
            let (i, o) = (inner.to_radians(), outer.to_radians());
            let n = 200_000;
            let sum: f64 = (0..n)
                .map(|k| falloff_f64(-1.0 + 2.0 * (k as f64 + 0.5) / n as f64, i, o))
                .sum();
            let numeric = 2.0 * std::f64::consts::PI * sum * 2.0 / n as f64;
            let exact = spot_power(i as f32, o as f32);
            assert!(
                (numeric - exact).abs() < 1e-4 * exact,
                "inner {inner}, outer {outer}: {numeric} against {exact}"
            );
        }
    }

    /// A directional light gives E · cos on any receiver, with an unbounded shadow ray.
    #[test]
    fn directional_light_gives_its_irradiance_times_the_cosine() {
        let direction = Vec3::new(0.3, -1.0, -0.2).normalize();
        let irradiance = Vec3::new(2.0, 1.5, 1.0);
        let scene = scene_with(
            Vec::new(),
            Vec::new(),
            vec![DirectionalLight {
                direction,
                irradiance,
            }],
        );
        for kind in [LightSamplerKind::Power, LightSamplerKind::Bvh] {
            let lights = LightSampler::with_kind(&scene, kind);
            let ls = lights
                .sample(&scene, Vec3::new(3.0, -2.0, 7.0), Vec3::Y, 0.9, [0.1, 0.2])
                .unwrap();
            assert!(ls.delta && ls.dist.is_infinite() && ls.pdf == 0.0);
            assert_eq!(ls.wi, -direction);
            let e = ls.radiance * ls.wi.dot(Vec3::Y);
            assert!((e - irradiance * direction.y.abs()).abs().max_element() < 1e-6);
        }
    }

    /// With the BVH, the directional lights are picked apart, each with probability
    /// 1/(n + 1) beside the BVH's lights, and `selection_pmf` says what `select` returned;
    /// with `power`, the CDF holds them by irradiance × π r².
    #[test]
    fn directional_lights_are_selected_apart_from_the_bvh_and_by_power() {
        let dir = |d: Vec3, e: f32| DirectionalLight {
            direction: d.normalize(),
            irradiance: Vec3::splat(e),
        };
        let scene = scene_with(
            vec![PointLight {
                position: Vec3::new(0.0, 2.0, 0.0),
                intensity: Vec3::splat(1.0),
            }],
            vec![SpotLight {
                position: Vec3::new(1.0, 2.0, 0.0),
                direction: -Vec3::Y,
                intensity: Vec3::splat(4.0),
                inner_angle: 0.3,
                outer_angle: 0.5,
            }],
            vec![dir(-Vec3::Y, 1.0), dir(Vec3::new(1.0, -1.0, 0.0), 3.0)],
        );
        let bvh = LightSampler::with_kind(&scene, LightSamplerKind::Bvh);
        assert_eq!(bvh.len(), 4);
        assert_eq!(bvh.directional(), (2, 2.0 / 3.0));
        let (p, n) = (Vec3::new(0.5, 0.0, 0.2), Vec3::Y);
        let mut seen = [0.0f64; 4];
        let m = 3000;
        for k in 0..m {
            let u = (k as f32 + 0.5) / m as f32;
            let (light, pmf) = bvh.select(p, n, u).unwrap();
            assert!((pmf - bvh.selection_pmf(p, n, light)).abs() < 1e-6);
            seen[light as usize] += 1.0 / m as f64;
        }
        for k in [2, 3] {
            assert!(
                (seen[k] - 1.0 / 3.0).abs() < 1e-3,
                "directional {k}: {seen:?}"
            );
            assert!((bvh.selection_pmf(p, n, k as u32) - 1.0 / 3.0).abs() < 1e-6);
        }
        let bvh_part = bvh.selection_pmf(p, n, 0) + bvh.selection_pmf(p, n, 1);
        assert!((bvh_part - 1.0 / 3.0).abs() < 1e-5, "{bvh_part}");

        let power = LightSampler::with_kind(&scene, LightSamplerKind::Power);
        let (_, pmf) = power.power_cdf();
        let r = scene_radius(&scene) as f64;
        let disc = std::f64::consts::PI * r * r;
        let watts = [
            4.0 * std::f64::consts::PI,
            4.0 * spot_power(0.3, 0.5),
            disc,
            3.0 * disc,
        ];
        let total: f64 = watts.iter().sum();
        for (k, w) in watts.iter().enumerate() {
            assert!(
                (pmf[k] as f64 - w / total).abs() < 1e-6,
                "light {k}: {pmf:?}"
            );
        }
        assert_eq!(power.directional(), (2, 0.0));
    }
}
