//! Instance poses over the shutter interval: translation and scale interpolate linearly,
//! rotation by slerp (the shorter arc); rays go into the instance's space at their time,
//! and an instance's bounds are swept conservatively over the whole interval.

use glam::{Quat, Vec3};

use crate::Ray;

/// p' = translate + rotate · (scale ∘ p), scale > 0 on every axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InstancePose {
    pub translate: Vec3,
    pub rotate: Quat,
    pub scale: Vec3,
}

impl InstancePose {
    pub const IDENTITY: InstancePose = InstancePose {
        translate: Vec3::ZERO,
        rotate: Quat::IDENTITY,
        scale: Vec3::ONE,
    };

    #[inline]
    pub fn to_world(&self, p: Vec3) -> Vec3 {
        self.translate + self.rotate * (self.scale * p)
    }

    /// A world-space direction in the instance's space (not renormalised, so ray
    /// parameters `t` are the same in both spaces).
    #[inline]
    pub fn dir_to_local(&self, d: Vec3) -> Vec3 {
        (self.rotate.conjugate() * d) / self.scale
    }

    #[inline]
    pub fn point_to_local(&self, p: Vec3) -> Vec3 {
        self.dir_to_local(p - self.translate)
    }

    /// A local normal in world space (inverse transpose), unit length.
    #[inline]
    pub fn normal_to_world(&self, n: Vec3) -> Vec3 {
        (self.rotate * (n / self.scale)).normalize_or_zero()
    }

    /// The ray in the instance's space: the same `t` range, the same hit parameters.
    #[inline]
    pub fn ray_to_local(&self, ray: &Ray) -> Ray {
        Ray {
            origin: self.point_to_local(ray.origin),
            tmin: ray.tmin,
            dir: self.dir_to_local(ray.dir),
            tmax: ray.tmax,
        }
    }
}

/// An instance's motion: its pose at shutter open and at shutter close.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InstanceMotion {
    pub open: InstancePose,
    pub close: InstancePose,
    /// Shutter open and close times (close >= open).
    pub shutter: [f32; 2],
}

impl InstanceMotion {
    pub fn fixed(pose: InstancePose) -> InstanceMotion {
        InstanceMotion {
            open: pose,
            close: pose,
            shutter: [0.0, 0.0],
        }
    }

    pub fn is_moving(&self) -> bool {
        self.open != self.close
    }

    /// Fraction of the shutter interval at `time`, clamped to [0, 1] (0 for an empty one).
    #[inline]
    pub fn fraction(&self, time: f32) -> f32 {
        let [open, close] = self.shutter;
        if close > open {
            ((time - open) / (close - open)).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// The pose at `time`; exactly `open` for a static instance.
    #[inline]
    pub fn pose_at(&self, time: f32) -> InstancePose {
        if !self.is_moving() {
            return self.open;
        }
        let s = self.fraction(time);
        InstancePose {
            translate: self.open.translate.lerp(self.close.translate, s),
            rotate: self.open.rotate.slerp(self.close.rotate, s),
            scale: self.open.scale.lerp(self.close.scale, s),
        }
    }

    /// World bounds of local bounds `(lo, hi)` over the whole shutter interval. Without a
    /// rotation change every corner moves on a straight line, so the boxes at open and close
    /// bound it exactly. With one, the interval is cut into `ROTATION_STEPS` pieces: over a
    /// piece turning by Δθ a corner at distance ≤ `reach` from the instance origin strays
    /// at most reach·(1 − cos(Δθ/2)) from its chord, plus what the scale change carried
    /// round adds (≤ |Δscale ∘ c|·2 sin(Δθ/2)); each piece's end boxes are dilated by that.
    pub fn swept_bounds(&self, (lo, hi): (Vec3, Vec3)) -> (Vec3, Vec3) {
        const ROTATION_STEPS: usize = 16;
        let cs = corners(lo, hi);
        let mut out = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        let mut add = |p: Vec3, pad: f32| {
            out.0 = out.0.min(p - Vec3::splat(pad));
            out.1 = out.1.max(p + Vec3::splat(pad));
        };
        let pose_at_fraction = |s: f32| InstancePose {
            translate: self.open.translate.lerp(self.close.translate, s),
            rotate: self.open.rotate.slerp(self.close.rotate, s),
            scale: self.open.scale.lerp(self.close.scale, s),
        };
        if self.open.rotate == self.close.rotate {
            for pose in [&self.open, &self.close] {
                for &c in &cs {
                    add(pose.to_world(c), 0.0);
                }
            }
        } else {
            let extent = cs.iter().map(|c| c.abs()).fold(Vec3::ZERO, Vec3::max);
            let reach = extent.length()
                * self
                    .open
                    .scale
                    .max_element()
                    .max(self.close.scale.max_element());
            let scale_step = ((self.close.scale - self.open.scale).abs() * extent).length()
                / ROTATION_STEPS as f32;
            let angle = self.open.rotate.angle_between(self.close.rotate) / ROTATION_STEPS as f32;
            let pad = reach * (1.0 - (angle * 0.5).cos()) + scale_step * 2.0 * (angle * 0.5).sin();
            for k in 0..=ROTATION_STEPS {
                let pose = pose_at_fraction(k as f32 / ROTATION_STEPS as f32);
                for &c in &cs {
                    add(pose.to_world(c), pad);
                }
            }
        }
        // A few float steps outwards: the corners were rounded.
        let pad = (out.0.abs().max(out.1.abs())) * (8.0 * f32::EPSILON) + f32::MIN_POSITIVE;
        (out.0 - pad, out.1 + pad)
    }
}

fn corners(lo: Vec3, hi: Vec3) -> [Vec3; 8] {
    std::array::from_fn(|i| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moving() -> InstanceMotion {
        InstanceMotion {
            open: InstancePose {
                translate: Vec3::new(1.0, 2.0, 3.0),
                rotate: Quat::from_rotation_y(0.3),
                scale: Vec3::new(1.0, 2.0, 0.5),
            },
            close: InstancePose {
                translate: Vec3::new(-4.0, 2.5, 3.0),
                rotate: Quat::from_rotation_x(1.2) * Quat::from_rotation_y(2.0),
                scale: Vec3::new(2.0, 1.0, 0.5),
            },
            shutter: [0.25, 0.75],
        }
    }

    #[test]
    fn ends_and_clamping() {
        let m = moving();
        assert_eq!(m.pose_at(0.25), {
            let mut p = m.open;
            p.rotate = m.open.rotate.slerp(m.close.rotate, 0.0);
            p
        });
        assert!((m.pose_at(0.75).translate - m.close.translate).length() < 1e-6);
        assert_eq!(m.pose_at(-3.0).translate, m.pose_at(0.25).translate);
        assert_eq!(m.pose_at(9.0).translate, m.pose_at(0.75).translate);
        assert!((m.pose_at(0.5).translate - Vec3::new(-1.5, 2.25, 3.0)).length() < 1e-6);
    }

    #[test]
    fn local_round_trip() {
        let m = moving();
        for k in 0..=10 {
            let pose = m.pose_at(0.25 + 0.05 * k as f32);
            let p = Vec3::new(0.3, -2.0, 5.0);
            let back = pose.to_world(pose.point_to_local(p));
            assert!((back - p).length() < 1e-5, "{back} vs {p}");
        }
    }

    #[test]
    fn swept_bounds_hold_every_pose() {
        let m = moving();
        let (lo, hi) = (Vec3::new(-1.0, -0.5, -2.0), Vec3::new(1.5, 0.5, 0.25));
        let (wlo, whi) = m.swept_bounds((lo, hi));
        for k in 0..=200 {
            let pose = m.pose_at(0.25 + 0.5 * k as f32 / 200.0);
            for c in corners(lo, hi) {
                let w = pose.to_world(c);
                assert!(w.cmpge(wlo).all() && w.cmple(whi).all(), "{w} outside");
            }
        }
        // A pure translation is bounded tightly by the two end boxes.
        let mut t = m;
        t.close.rotate = t.open.rotate;
        let (a, b) = t.swept_bounds((lo, hi));
        assert!((b - a).length() < (whi - wlo).length());
    }
}
