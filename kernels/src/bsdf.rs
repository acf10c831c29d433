//! BSDFs in the local shading frame (z = shading normal on the side of wo).
//!
//! - Lambert: f = Kd/π.
//! - Glossy (DESIGN §6): f = Kd/π + Ks·D·G/(4 cosθi cosθo), GGX D, separable Smith G =
//!   G1(wi)·G1(wo), no Fresnel, α = sqrt(2/(Ns+2)); the specular lobe is sampled from the
//!   distribution of visible normals (Heitz 2018), the lobe chosen by albedo luminance.
//! - Mirror: perfect reflection with reflectance R.
//! - Dielectric: Fresnel-weighted choice between reflection and refraction.

use std::f32::consts::{FRAC_1_PI, PI};

use glam::Vec3;
use rayflow_scenes::{Material, MaterialKind};

use crate::frame::{cosine_hemisphere, luminance};

#[derive(Clone, Copy, Debug)]
pub struct Bsdf {
    pub kind: MaterialKind,
    pub kd: Vec3,
    pub ks: Vec3,
    pub alpha: f32,
    pub ior: f32,
    /// Probability of sampling the glossy lobe (Glossy only).
    pub p_spec: f32,
}

/// A sampled direction: wi (local), the BSDF value times |cos θi| over the pdf, the pdf
/// (0 for a delta lobe, which MIS treats as "specular"), and the relative index of
/// refraction η = n_t / n_i the direction crosses into (1 for every reflection; a
/// refraction's weight carries the 1/η² that the roulette divides back out, material.rs).
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    pub wi: Vec3,
    pub weight: Vec3,
    pub pdf: f32,
    pub delta: bool,
    pub eta: f32,
}

impl Bsdf {
    pub fn from_material(m: &Material) -> Bsdf {
        let (ld, ls) = (luminance(m.kd), luminance(m.ks));
        let p_spec = if m.kind == MaterialKind::Glossy && ld + ls > 0.0 {
            ls / (ld + ls)
        } else {
            0.0
        };
        Bsdf {
            kind: m.kind,
            kd: m.kd,
            ks: m.ks,
            alpha: m.alpha.max(1e-4),
            ior: m.ior,
            p_spec,
        }
    }

    /// True if every lobe is a delta (no light sampling at such a vertex).
    #[inline]
    pub fn is_delta(&self) -> bool {
        matches!(self.kind, MaterialKind::Mirror | MaterialKind::Dielectric)
    }

    /// f(wo, wi) for local directions on the reflection side (both z > 0).
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return Vec3::ZERO;
        }
        match self.kind {
            MaterialKind::Diffuse => self.kd * FRAC_1_PI,
            MaterialKind::Glossy => {
                self.kd * FRAC_1_PI + self.ks * ggx_reflection(wo, wi, self.alpha)
            }
            _ => Vec3::ZERO,
        }
    }

    /// Solid-angle pdf of sampling wi given wo.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        match self.kind {
            MaterialKind::Diffuse => wi.z * FRAC_1_PI,
            MaterialKind::Glossy => {
                (1.0 - self.p_spec) * wi.z * FRAC_1_PI
                    + self.p_spec * ggx_reflection_pdf(wo, wi, self.alpha)
            }
            _ => 0.0,
        }
    }

    /// Sample wi. `u_lobe` picks the lobe, `u` the direction. `wo` local; for dielectrics
    /// wo.z may be negative (inside); for the others the caller flips to wo.z > 0.
    #[inline]
    pub fn sample(&self, wo: Vec3, u_lobe: f32, u: [f32; 2]) -> Option<BsdfSample> {
        match self.kind {
            MaterialKind::Diffuse => {
                if wo.z <= 0.0 {
                    return None;
                }
                let wi = cosine_hemisphere(u);
                if wi.z <= 0.0 {
                    return None;
                }
                Some(BsdfSample {
                    wi,
                    weight: self.kd,
                    pdf: wi.z * FRAC_1_PI,
                    delta: false,
                    eta: 1.0,
                })
            }
            MaterialKind::Glossy => {
                if wo.z <= 0.0 {
                    return None;
                }
                let wi = if u_lobe < self.p_spec {
                    let h = sample_ggx_vndf(wo, self.alpha, u);
                    2.0 * wo.dot(h) * h - wo
                } else {
                    cosine_hemisphere(u)
                };
                if wi.z <= 0.0 {
                    return None;
                }
                let pdf = self.pdf(wo, wi);
                if pdf <= 0.0 {
                    return None;
                }
                let f = self.eval(wo, wi);
                Some(BsdfSample {
                    wi,
                    weight: f * (wi.z / pdf),
                    pdf,
                    delta: false,
                    eta: 1.0,
                })
            }
            MaterialKind::Mirror => {
                if wo.z <= 0.0 {
                    return None;
                }
                let r = if self.ks.max_element() > 0.0 {
                    self.ks
                } else {
                    Vec3::ONE
                };
                Some(BsdfSample {
                    wi: Vec3::new(-wo.x, -wo.y, wo.z),
                    weight: r,
                    pdf: 0.0,
                    delta: true,
                    eta: 1.0,
                })
            }
            MaterialKind::Dielectric => {
                // Entering when wo is on the normal's side.
                let entering = wo.z > 0.0;
                let eta = if entering { self.ior } else { 1.0 / self.ior };
                let cos_o = wo.z.abs();
                let f = fresnel_dielectric(cos_o, eta);
                let n = if entering { Vec3::Z } else { -Vec3::Z };
                if u_lobe < f {
                    let wi = Vec3::new(-wo.x, -wo.y, wo.z);
                    Some(BsdfSample {
                        wi,
                        weight: Vec3::ONE,
                        pdf: 0.0,
                        delta: true,
                        eta: 1.0,
                    })
                } else {
                    // Refraction (Snell), radiance scaled by 1/eta² (non-symmetric transport).
                    let sin2_t = (1.0 - cos_o * cos_o) / (eta * eta);
                    if sin2_t >= 1.0 {
                        return None; // total internal reflection was taken with f == 1
                    }
                    let cos_t = (1.0 - sin2_t).sqrt();
                    let wi = -wo / eta + n * (cos_o / eta - cos_t);
                    Some(BsdfSample {
                        wi: wi.normalize(),
                        weight: Vec3::splat(1.0 / (eta * eta)),
                        pdf: 0.0,
                        delta: true,
                        eta,
                    })
                }
            }
        }
    }
}

/// The lobes of a Glossy BSDF evaluated apart, for the hybrid integrator: its diffuse lobe
/// is covered by the irradiance cache (and by light sampling alone), its glossy lobe by the
/// path continuing through it (light sampling MIS-weighted against glossy-only sampling).
impl Bsdf {
    /// Kd/π on the reflection side (Diffuse and Glossy), else 0.
    #[inline]
    pub fn eval_diffuse_lobe(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return Vec3::ZERO;
        }
        match self.kind {
            MaterialKind::Diffuse | MaterialKind::Glossy => self.kd * FRAC_1_PI,
            _ => Vec3::ZERO,
        }
    }

    /// The GGX lobe alone (Glossy only): f − Kd/π.
    #[inline]
    pub fn eval_glossy_lobe(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if self.kind != MaterialKind::Glossy || wo.z <= 0.0 || wi.z <= 0.0 {
            return Vec3::ZERO;
        }
        self.ks * ggx_reflection(wo, wi, self.alpha)
    }

    /// True if the BSDF has a glossy lobe worth continuing a path through.
    #[inline]
    pub fn has_glossy_lobe(&self) -> bool {
        self.kind == MaterialKind::Glossy && self.ks.max_element() > 0.0
    }

    /// Solid-angle pdf of [`Bsdf::sample_glossy_lobe`].
    #[inline]
    pub fn glossy_lobe_pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if !self.has_glossy_lobe() || wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        ggx_reflection_pdf(wo, wi, self.alpha)
    }

    /// Sample the glossy lobe only (VNDF), weight = f_glossy·cos θi / pdf.
    #[inline]
    pub fn sample_glossy_lobe(&self, wo: Vec3, u: [f32; 2]) -> Option<BsdfSample> {
        if !self.has_glossy_lobe() || wo.z <= 0.0 {
            return None;
        }
        let h = sample_ggx_vndf(wo, self.alpha, u);
        let wi = 2.0 * wo.dot(h) * h - wo;
        if wi.z <= 0.0 {
            return None;
        }
        let pdf = self.glossy_lobe_pdf(wo, wi);
        if pdf <= 0.0 {
            return None;
        }
        Some(BsdfSample {
            wi,
            weight: self.eval_glossy_lobe(wo, wi) * (wi.z / pdf),
            pdf,
            delta: false,
            eta: 1.0,
        })
    }
}

/// Unpolarised Fresnel reflectance of a dielectric interface; eta = n_t / n_i.
#[inline]
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    0.5 * (rs * rs + rp * rp)
}

/// GGX normal distribution D(h), local h.
#[inline]
pub fn ggx_d(h: Vec3, alpha: f32) -> f32 {
    if h.z <= 0.0 {
        return 0.0;
    }
    let a2 = alpha * alpha;
    let c2 = h.z * h.z;
    let d = c2 * (a2 - 1.0) + 1.0;
    a2 / (PI * d * d)
}

/// Smith G1 for GGX.
#[inline]
pub fn smith_g1(w: Vec3, alpha: f32) -> f32 {
    let c2 = w.z * w.z;
    if c2 <= 0.0 {
        return 0.0;
    }
    let tan2 = ((1.0 - c2) / c2).max(0.0);
    2.0 / (1.0 + (1.0 + alpha * alpha * tan2).sqrt())
}

/// D·G/(4 cosθi cosθo), both directions above the surface.
#[inline]
pub fn ggx_reflection(wo: Vec3, wi: Vec3, alpha: f32) -> f32 {
    let h = wo + wi;
    if h.length_squared() == 0.0 {
        return 0.0;
    }
    let h = h.normalize();
    ggx_d(h, alpha) * smith_g1(wo, alpha) * smith_g1(wi, alpha) / (4.0 * wo.z * wi.z)
}

/// pdf of wi under VNDF sampling: G1(wo)·D(h)/(4 cosθo).
#[inline]
pub fn ggx_reflection_pdf(wo: Vec3, wi: Vec3, alpha: f32) -> f32 {
    let h = wo + wi;
    if h.length_squared() == 0.0 {
        return 0.0;
    }
    let h = h.normalize();
    smith_g1(wo, alpha) * ggx_d(h, alpha) / (4.0 * wo.z)
}

/// Sample a visible normal (Heitz 2018, "Sampling the GGX Distribution of Visible Normals").
#[inline]
pub fn sample_ggx_vndf(wo: Vec3, alpha: f32, u: [f32; 2]) -> Vec3 {
    let vh = Vec3::new(alpha * wo.x, alpha * wo.y, wo.z).normalize();
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = if lensq > 0.0 {
        Vec3::new(-vh.y, vh.x, 0.0) / lensq.sqrt()
    } else {
        Vec3::X
    };
    let t2 = vh.cross(t1);
    let r = u[0].sqrt();
    let phi = 2.0 * PI * u[1];
    let p1 = r * phi.cos();
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * r * phi.sin();
    let nh = t1 * p1 + t2 * p2 + vh * (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
    Vec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(1e-6)).normalize()
}
