//! The hemisphere of a record in M×N stratified sectors (cosine-weighted: M strata in
//! cos²θ, N in φ), and the reduction of the sector radiance into irradiance, harmonic mean
//! distance and the rotation and translation gradients (Ward & Heckbert 1992, in the
//! sector form of Křivánek et al. 2005).
//!
//! Directions are made in the record's tangent frame (t, b, n) and rotated to the world;
//! the gradients are computed in that frame and rotated back.
//!
//! The reduction also estimates how far the record's irradiance can be trusted: the
//! relative standard error of the sector sum ([`relative_error`]), from which the cache
//! rejects records that rest on a handful of bright gather paths.

use std::f32::consts::PI;

use glam::Vec3;

/// M strata in θ (uniform in cos²θ, so each has the same cosine-weighted measure), N in φ.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SectorLayout {
    pub m: u32,
    pub n: u32,
}

impl SectorLayout {
    pub fn count(&self) -> usize {
        (self.m * self.n) as usize
    }

    /// Sample index of sector (j, k): θ stratum j, φ sector k.
    #[inline]
    pub fn index(&self, j: u32, k: u32) -> usize {
        (j * self.n + k) as usize
    }

    /// A cosine-distributed direction inside sector `s` (= j·N + k), tangent space (z up),
    /// jittered by `xi`.
    #[inline]
    pub fn direction(&self, s: u32, xi: [f32; 2]) -> Vec3 {
        let (j, k) = (s / self.n, s % self.n);
        let u = ((j as f32 + xi[0]) / self.m as f32).min(1.0);
        let cos_t = (1.0 - u).max(0.0).sqrt();
        let sin_t = u.sqrt();
        let phi = 2.0 * PI * (k as f32 + xi[1]) / self.n as f32;
        Vec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t)
    }
}

/// What one record's gather yields, in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gathered {
    pub irradiance: Vec3,
    /// M·N / Σ 1/rⱼₖ (infinite when no gather ray hit anything).
    pub harmonic_distance: f32,
    pub rot_grad: [Vec3; 3],
    pub trans_grad: [Vec3; 3],
    /// Estimated relative standard error of `irradiance` (luminance), see
    /// [`relative_error`].
    pub rel_error: f32,
}

/// Luminance weights of linear RGB (Rec. 709), the channel the reliability is judged on.
pub const LUMINANCE: Vec3 = Vec3::new(0.2126, 0.7152, 0.0722);

/// The relative standard error of a stratified sector sum Σ yₛ (y: each sector's
/// luminance, `y[j·N + k]`), estimated from the differences of φ-neighbours within each θ
/// stratum. With one sample per stratum the within-stratum variance σₖ² cannot be seen
/// directly, but adjacent strata differ little in mean, so E[(yₖ − yₖ₊₁)²] = σₖ² + σₖ₊₁²
/// plus their difference in mean (which only makes the estimate conservative). Over the N
/// cyclic pairs of a stratum row each sector is in two pairs: Var(Σy) = Σσ² ≈
/// ½ Σ (yₖ − yₖ₊₁)². A smoothly varying hemisphere gives a small value; one sector holding
/// most of the sum gives about 1 however bright it is, so the error does not hide behind a
/// large mean. 0 for an all-dark hemisphere (the record is then exactly 0).
pub fn relative_error(layout: SectorLayout, y: &[f32]) -> f32 {
    let (m, n) = (layout.m as usize, layout.n as usize);
    let mut sum = 0.0f64;
    let mut diff2 = 0.0f64;
    for j in 0..m {
        for k in 0..n {
            let a = y[j * n + k] as f64;
            let b = y[j * n + (k + 1) % n] as f64;
            sum += a;
            diff2 += (a - b) * (a - b);
        }
    }
    if sum > 0.0 {
        ((0.5 * diff2).sqrt() / sum) as f32
    } else {
        0.0
    }
}

/// Reduce the sector radiance `radiance[j·N + k]` and first-hit distances `distance[...]`
/// (infinite for a ray that hit nothing) into irradiance and gradients. `frame` = (t, b, n)
/// is the tangent frame the directions were made in.
pub fn reduce(
    layout: SectorLayout,
    radiance: &[Vec3],
    distance: &[f32],
    frame: (Vec3, Vec3, Vec3),
) -> Gathered {
    let (m, n) = (layout.m as usize, layout.n as usize);
    assert_eq!(radiance.len(), m * n, "one radiance per sector");
    assert_eq!(distance.len(), m * n, "one distance per sector");
    let l = |j: usize, k: usize| radiance[j * n + k];
    let r = |j: usize, k: usize| distance[j * n + k];

    let mut sum = Vec3::ZERO;
    let mut inv_dist = 0.0f64;
    for (li, &d) in radiance.iter().zip(distance) {
        sum += *li;
        if d > 0.0 {
            inv_dist += 1.0 / d as f64;
        }
    }
    let irradiance = sum * (PI / (m * n) as f32);
    let harmonic_distance = if inv_dist > 0.0 {
        ((m * n) as f64 / inv_dist) as f32
    } else {
        f32::INFINITY
    };

    // Stratum boundaries: cos²θⱼ⁻ = 1 − j/M, so sinθⱼ⁻ = sqrt(j/M).
    let sin_minus = |j: usize| (j as f32 / m as f32).sqrt();
    let cos2_minus = |j: usize| 1.0 - j as f32 / m as f32;
    // Rotation weight of stratum j: the mean of tanθ over it (with u = sin²θ,
    // ∫tanθ du = θ − sinθcosθ), exact for radiance constant within the stratum; tanθ at
    // the centre would underestimate the last stratum, where tanθ is unbounded.
    let tan_mean = |j: usize| {
        let g = |u: f32| {
            let u = u.clamp(0.0, 1.0);
            let (s, c) = (u.sqrt(), (1.0 - u).sqrt());
            s.asin() - s * c
        };
        (g((j + 1) as f32 / m as f32) - g(j as f32 / m as f32)) * m as f32
    };
    let inv_min = |a: f32, b: f32| {
        let d = a.min(b);
        if d > 0.0 && d.is_finite() {
            1.0 / d
        } else {
            0.0
        }
    };

    let mut rot = [Vec3::ZERO; 3];
    let mut trans = [Vec3::ZERO; 3];
    let dphi = 2.0 * PI / n as f32;
    for k in 0..n {
        let phi_c = dphi * (k as f32 + 0.5);
        let phi_minus = dphi * k as f32;
        let u_k = Vec3::new(phi_c.cos(), phi_c.sin(), 0.0);
        // Perpendicular to the sector's centre and to its lower boundary, in the base plane.
        let v_k = Vec3::new(-phi_c.sin(), phi_c.cos(), 0.0);
        let v_minus = Vec3::new(-phi_minus.sin(), phi_minus.cos(), 0.0);
        let kp = (k + n - 1) % n;

        // Rotation: Σⱼ tanθⱼ Lⱼₖ along vₖ (sign so that E(n) ≈ E + (nᵢ × n)·∇r).
        let mut rsum = Vec3::ZERO;
        for j in 0..m {
            rsum += l(j, k) * tan_mean(j);
        }
        // Translation, θ boundaries: radiance change across the boundary between strata
        // j−1 and j, over the nearer of the two hit distances.
        let mut tsum_theta = Vec3::ZERO;
        for j in 1..m {
            let w = sin_minus(j) * cos2_minus(j) * inv_min(r(j, k), r(j - 1, k));
            tsum_theta += (l(j, k) - l(j - 1, k)) * w;
        }
        // Translation, φ boundaries: between sectors k−1 and k.
        let mut tsum_phi = Vec3::ZERO;
        for j in 0..m {
            let w = (sin_minus(j + 1) - sin_minus(j)) * inv_min(r(j, k), r(j, kp));
            tsum_phi += (l(j, k) - l(j, kp)) * w;
        }
        for c in 0..3 {
            rot[c] += v_k * rsum[c];
            trans[c] += u_k * (dphi * tsum_theta[c]) + v_minus * tsum_phi[c];
        }
    }
    let (t, b, nn) = frame;
    let to_world = |v: Vec3| t * v.x + b * v.y + nn * v.z;
    let rscale = PI / (m * n) as f32;
    let luminance: Vec<f32> = radiance.iter().map(|l| l.dot(LUMINANCE)).collect();
    Gathered {
        irradiance,
        harmonic_distance,
        rot_grad: rot.map(|g| to_world(g * rscale)),
        trans_grad: trans.map(to_world),
        rel_error: relative_error(layout, &luminance),
    }
}

/// The translation gradients a record may extrapolate with. The gradient is measured at the
/// scale of the gather's hit distances (their harmonic mean `harmonic`): a record whose
/// radius the footprint bounds raised above that scale would carry it over distances it
/// says nothing about, so it is scaled by harmonic / radius. A gather ray that grazes an
/// adjacent facet at a crease hits at nearly zero distance and makes the gradient
/// thousands of times the irradiance over the record's radius: extrapolated to a
/// neighbouring pixel, that is a speck hundreds of times too bright that no sample count
/// averages away. Then each channel's gradient is capped at Eᶜ / (a·R), so that within the
/// record's influence sphere (radius a·R) the extrapolation stays within [0, 2E].
pub fn limit_translation_gradients(
    grad: [Vec3; 3],
    irradiance: Vec3,
    harmonic: f32,
    radius: f32,
    accuracy: f32,
) -> [Vec3; 3] {
    let scale = if harmonic < radius && radius > 0.0 {
        (harmonic / radius).max(0.0)
    } else {
        1.0
    };
    let reach = accuracy * radius;
    let mut out = grad;
    for (c, g) in out.iter_mut().enumerate() {
        let g2 = *g * scale;
        let cap = irradiance[c].max(0.0) / reach;
        let len = g2.length();
        *g = if len > cap && len > 0.0 {
            g2 * (cap / len)
        } else if len.is_finite() {
            g2
        } else {
            Vec3::ZERO
        };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRAME: (Vec3, Vec3, Vec3) = (Vec3::X, Vec3::Y, Vec3::Z);

    fn gather(layout: SectorLayout, f: impl Fn(Vec3) -> (Vec3, f32)) -> Gathered {
        let mut l = Vec::new();
        let mut d = Vec::new();
        for s in 0..layout.count() as u32 {
            // Strata centres: a deterministic "jitter".
            let (li, di) = f(layout.direction(s, [0.5, 0.5]));
            l.push(li);
            d.push(di);
        }
        reduce(layout, &l, &d, FRAME)
    }

    /// The estimate against the spread of many independent gathers of one hemisphere, and
    /// on the two cases it exists for: a smooth hemisphere is reliable, a single bright
    /// sector is not, however bright.
    #[test]
    fn relative_error_predicts_the_spread_of_repeated_gathers() {
        let lay = SectorLayout { m: 12, n: 36 };
        // A hemisphere with a smooth gradient and a bright window, sampled with jitter.
        let field = |w: Vec3| 0.3 + 0.5 * w.x.max(0.0) + if w.z > 0.9 { 2.0 } else { 0.0 };
        let mut rnd = crate::cache::xorshift_unit(5);
        let mut sums = Vec::new();
        let mut predicted = 0.0f64;
        let trials = 400;
        for _ in 0..trials {
            let y: Vec<f32> = (0..lay.count() as u32)
                .map(|s| field(lay.direction(s, [rnd(), rnd()])))
                .collect();
            let total: f64 = y.iter().map(|&v| v as f64).sum();
            predicted += (relative_error(lay, &y) as f64 * total).powi(2);
            sums.push(total);
        }
        let mean = sums.iter().sum::<f64>() / trials as f64;
        let var = sums.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / (trials - 1) as f64;
        let predicted = predicted / trials as f64;
        // Conservative (never below the real spread), and within a small factor of it.
        assert!(
            predicted >= var && predicted < 6.0 * var,
            "predicted variance {predicted:.3e}, observed {var:.3e}"
        );
        let smooth = relative_error(lay, &vec![0.7; lay.count()]);
        assert_eq!(smooth, 0.0);
        for spike in [10.0f32, 1e3, 1e6] {
            let mut y = vec![1e-3f32; lay.count()];
            y[77] = spike;
            let e = relative_error(lay, &y);
            assert!(e > 0.9 && e < 1.01, "one bright sector of {spike}: {e}");
        }
        assert_eq!(relative_error(lay, &vec![0.0; lay.count()]), 0.0);
    }

    #[test]
    fn directions_are_unit_and_in_their_sector() {
        let lay = SectorLayout { m: 4, n: 8 };
        for s in 0..lay.count() as u32 {
            let d = lay.direction(s, [0.3, 0.7]);
            assert!((d.length() - 1.0).abs() < 1e-5 && d.z > 0.0);
            let (j, k) = (s / 8, s % 8);
            let u = 1.0 - d.z * d.z;
            assert!(u >= j as f32 / 4.0 - 1e-5 && u <= (j + 1) as f32 / 4.0 + 1e-5);
            let phi = d.y.atan2(d.x).rem_euclid(2.0 * PI);
            assert!(phi >= k as f32 * PI / 4.0 - 1e-4 && phi <= (k + 1) as f32 * PI / 4.0 + 1e-4);
        }
    }

    #[test]
    fn constant_radiance_gives_pi_l_and_zero_gradients() {
        let lay = SectorLayout { m: 8, n: 24 };
        let g = gather(lay, |_| (Vec3::new(1.0, 2.0, 0.5), 3.0));
        let want = Vec3::new(1.0, 2.0, 0.5) * PI;
        assert!((g.irradiance - want).abs().max_element() < 1e-5 * want.max_element());
        assert!((g.harmonic_distance - 3.0).abs() < 1e-5);
        for c in 0..3 {
            assert_eq!(g.trans_grad[c], Vec3::ZERO);
            assert!(g.rot_grad[c].length() < 1e-5, "{:?}", g.rot_grad[c]);
        }
    }

    #[test]
    fn rotation_gradient_predicts_a_linear_radiance_field() {
        // L(ω) = 1 + c·(ω·a): E(n) = π + c·(2π/3)(a·n). Tilting n = z by δ towards a unit
        // m ⊥ z gives nᵢ × n = δ(z × m) and ΔE = c(2π/3)δ(a·m), so ∇r = c(2π/3)(z × a).
        let lay = SectorLayout { m: 32, n: 64 };
        let (c, a) = (0.5f32, Vec3::new(0.6, -0.8, 0.0));
        let g = gather(lay, |w| (Vec3::splat(1.0 + c * w.dot(a)), 1.0));
        let want = Vec3::new(-a.y, a.x, 0.0) * (c * 2.0 * PI / 3.0);
        let got = g.rot_grad[0];
        assert!(
            (got - want).length() < 0.03 * want.length(),
            "rotation gradient {got:?}, expected {want:?}"
        );
    }

    /// Radiance and distance seen from `p` looking along `w` under an infinite ceiling at
    /// height `h` that emits 1 where x > 0 and 0.2 elsewhere.
    fn ceiling(p: Vec3, w: Vec3, h: f32) -> (Vec3, f32) {
        let t = (h - p.z) / w.z;
        let x = p.x + t * w.x;
        (Vec3::splat(if x > 0.0 { 1.0 } else { 0.2 }), t)
    }

    #[test]
    fn translation_gradient_matches_the_analytic_derivative() {
        // Under the step ceiling E(x) = 0.2π + 0.8·(π/2)(1 + x/sqrt(x² + h²)) (a lit
        // half-plane seen from below), so dE/dx = 0.4π·h²/(x² + h²)^{3/2} and dE/dy = 0.
        let lay = SectorLayout { m: 48, n: 96 };
        let h = 1.0f32;
        for x0 in [-0.3f32, 0.0, 0.4] {
            let p = Vec3::new(x0, 0.0, 0.0);
            let g = gather(lay, |w| ceiling(p, w, h));
            let want = 0.4 * PI * h * h / (x0 * x0 + h * h).powf(1.5);
            let e_want = 0.2 * PI + 0.4 * PI * (1.0 + x0 / (x0 * x0 + h * h).sqrt());
            assert!(
                (g.irradiance.x - e_want).abs() < 0.01 * e_want,
                "E {:?} vs {e_want}",
                g.irradiance
            );
            let got = g.trans_grad[0];
            assert!(
                (got.x - want).abs() < 0.1 * want,
                "x0 {x0}: gradient {got:?}, expected {want} along x"
            );
            assert!(got.y.abs() < 0.02 * want, "no y dependence: {got:?}");
        }
    }

    /// A grazing gather hit's gradient (the flat Conference room's chair leg: 4760 per
    /// metre on an irradiance of 0.044, radius raised to 0.0079 over a harmonic distance of
    /// 3e-5) comes out scaled to the gather's scale and capped so that the extrapolation
    /// over the influence sphere stays within [0, 2E]; a gradient at the gather's own scale
    /// and within the cap is kept as it is.
    #[test]
    fn translation_gradients_are_limited_to_the_gathers_scale_and_the_cap() {
        let e = Vec3::new(0.074, 0.044, 0.036);
        let steep = [Vec3::new(4760.0, 0.0, 0.0); 3];
        let g = limit_translation_gradients(steep, e, 3e-5, 0.0079, 0.4);
        for c in 0..3 {
            let reach = g[c].length() * 0.4 * 0.0079;
            assert!(
                reach <= e[c] * (1.0 + 1e-5),
                "channel {c}: {reach} vs {}",
                e[c]
            );
            assert!(g[c].x > 0.0, "the direction is kept");
        }
        let mild = [Vec3::new(0.5, -0.2, 0.1); 3];
        assert_eq!(
            limit_translation_gradients(mild, Vec3::ONE, 0.3, 0.2, 0.4),
            mild
        );
        // Scaled by harmonic / radius where the footprint bounds raised the radius.
        let g = limit_translation_gradients(mild, Vec3::ONE, 0.1, 0.2, 0.4);
        assert!((g[0] - mild[0] * 0.5).length() < 1e-6);
        let bad = [Vec3::splat(f32::NAN); 3];
        assert_eq!(
            limit_translation_gradients(bad, Vec3::ONE, 0.1, 0.2, 0.4),
            [Vec3::ZERO; 3]
        );
    }
}
