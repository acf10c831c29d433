//! Ward's interpolation: the weight of a record at a query point, the behind test, and the
//! gradient-extrapolated irradiance (clamped at zero) blended over the valid records.

use std::cmp::Ordering;

use glam::Vec3;

use super::record::Record;

/// Ward's error threshold and the behind-test tolerance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WardParams {
    /// a: a record is valid where its error estimate d/R + sqrt(1 − n·nᵢ) is below a, so
    /// its influence is the sphere of radius a·R around it.
    pub accuracy: f32,
    /// A record lies in front of the query (and is rejected) when
    /// (p − pᵢ)·(n + nᵢ)/2 < −tolerance·R.
    pub behind_tolerance: f32,
}

impl Default for WardParams {
    fn default() -> Self {
        WardParams {
            accuracy: 0.4,
            behind_tolerance: 0.05,
        }
    }
}

impl WardParams {
    /// Radius of the sphere outside which a record is never valid.
    #[inline]
    pub fn influence_radius(&self, r: &Record) -> f32 {
        self.accuracy * r.radius()
    }
}

/// Ward's error estimate εᵢ(p, n) = |p − pᵢ|/Rᵢ + sqrt(1 − n·nᵢ); the weight is 1/εᵢ.
#[inline]
pub fn ward_error(r: &Record, p: Vec3, n: Vec3) -> f32 {
    let d = (p - r.position()).length();
    let c = (1.0 - n.dot(r.normal())).max(0.0).sqrt();
    d / r.radius() + c
}

/// Ward's behind test: is record `r` in front of the query point (so that it sees
/// a different part of the scene)?
#[inline]
pub fn in_front(r: &Record, p: Vec3, n: Vec3, params: &WardParams) -> bool {
    let d = (p - r.position()).dot((n + r.normal()) * 0.5);
    d < -params.behind_tolerance * r.radius()
}

/// The record's weight at (p, n) when it is valid there, else None.
#[inline]
pub fn valid_weight(r: &Record, p: Vec3, n: Vec3, params: &WardParams) -> Option<f32> {
    let e = ward_error(r, p, n);
    // Not below the accuracy, or not comparable to it (NaN): invalid.
    if e.partial_cmp(&params.accuracy).is_none_or(Ordering::is_ge) || in_front(r, p, n, params) {
        return None;
    }
    // e = 0 (the query is the record itself): a large finite weight keeps sums finite.
    Some(1.0 / e.max(1e-6))
}

/// Irradiance of record `r` extrapolated to (p, n) with its gradients, clamped at zero.
#[inline]
pub fn extrapolate(r: &Record, p: Vec3, n: Vec3) -> Vec3 {
    let rot = r.normal().cross(n);
    let dp = p - r.position();
    let e = r.irradiance();
    Vec3::new(
        e.x + rot.dot(r.rot_grad(0)) + dp.dot(r.trans_grad(0)),
        e.y + rot.dot(r.rot_grad(1)) + dp.dot(r.trans_grad(1)),
        e.z + rot.dot(r.rot_grad(2)) + dp.dot(r.trans_grad(2)),
    )
    .max(Vec3::ZERO)
}

/// Result of one lookup.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interpolated {
    pub irradiance: Vec3,
    /// Records that contributed.
    pub records: u32,
}

/// Blend the valid records among `candidates` (indices into `records`). The candidates are
/// sorted first, so every lookup structure sums in the same order and returns bit-identical
/// results. None: no valid record (a miss).
pub fn blend(
    records: &[Record],
    candidates: &mut [u32],
    p: Vec3,
    n: Vec3,
    params: &WardParams,
) -> Option<Interpolated> {
    candidates.sort_unstable();
    let mut sum = Vec3::ZERO;
    let mut wsum = 0.0f32;
    let mut count = 0u32;
    let mut last = u32::MAX;
    for &i in candidates.iter() {
        if i == last {
            continue;
        }
        last = i;
        let r = &records[i as usize];
        if let Some(w) = valid_weight(r, p, n, params) {
            sum += extrapolate(r, p, n) * w;
            wsum += w;
            count += 1;
        }
    }
    (count > 0).then(|| Interpolated {
        irradiance: sum / wsum,
        records: count,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(p: Vec3, n: Vec3, radius: f32, e: f32) -> Record {
        Record::new(p, n, 0.01, Vec3::splat(e), radius, radius)
    }

    #[test]
    fn validity_is_the_sphere_of_radius_a_r_on_a_plane() {
        let params = WardParams::default();
        let r = rec(Vec3::ZERO, Vec3::Z, 1.0, 1.0);
        let a = params.accuracy;
        assert!(valid_weight(&r, Vec3::new(a * 0.99, 0.0, 0.0), Vec3::Z, &params).is_some());
        assert!(valid_weight(&r, Vec3::new(a * 1.01, 0.0, 0.0), Vec3::Z, &params).is_none());
        // A tilted normal shrinks the valid region.
        let n = Vec3::new(0.3, 0.0, 1.0).normalize();
        assert!(valid_weight(&r, Vec3::new(a * 0.9, 0.0, 0.0), n, &params).is_none());
    }

    #[test]
    fn behind_test_rejects_records_in_front_of_the_query() {
        let params = WardParams::default();
        let r = rec(Vec3::new(0.0, 0.0, 0.1), Vec3::Z, 1.0, 1.0);
        // The query lies below the record's plane by 0.1 R > tolerance: rejected.
        assert!(in_front(&r, Vec3::ZERO, Vec3::Z, &params));
        let above = rec(Vec3::new(0.0, 0.0, -0.1), Vec3::Z, 1.0, 1.0);
        assert!(!in_front(&above, Vec3::ZERO, Vec3::Z, &params));
    }

    #[test]
    fn extrapolation_uses_both_gradients_and_clamps_at_zero() {
        let mut r = rec(Vec3::ZERO, Vec3::Z, 1.0, 1.0);
        r.trans_grad = [[2.0, 0.0, 0.0, 0.0]; 3];
        r.rot_grad = [[0.0, 3.0, 0.0, 0.0]; 3];
        let e = extrapolate(&r, Vec3::new(0.1, 0.0, 0.0), Vec3::Z);
        assert!((e.x - 1.2).abs() < 1e-6);
        // n = z rotated towards x by δ: nᵢ × n = δ ŷ.
        let n = Vec3::new(0.01, 0.0, 1.0).normalize();
        let e = extrapolate(&r, Vec3::ZERO, n);
        assert!((e.x - (1.0 + 3.0 * 0.01 / (1.0f32 + 1e-4).sqrt())).abs() < 1e-5);
        let e = extrapolate(&r, Vec3::new(-1.0, 0.0, 0.0), Vec3::Z);
        assert_eq!(e, Vec3::ZERO);
    }

    #[test]
    fn blend_is_a_weighted_mean_and_order_independent() {
        let params = WardParams::default();
        let rs = vec![
            rec(Vec3::new(0.1, 0.0, 0.0), Vec3::Z, 1.0, 1.0),
            rec(Vec3::new(-0.05, 0.0, 0.0), Vec3::Z, 1.0, 3.0),
        ];
        let a = blend(&rs, &mut [0, 1], Vec3::ZERO, Vec3::Z, &params).unwrap();
        let b = blend(&rs, &mut [1, 0, 1], Vec3::ZERO, Vec3::Z, &params).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.records, 2);
        // Weights 1/0.1 and 1/0.05: (10·1 + 20·3)/30.
        assert!((a.irradiance.x - 70.0 / 30.0).abs() < 1e-5);
        assert!(blend(&rs, &mut [], Vec3::ZERO, Vec3::Z, &params).is_none());
    }
}
