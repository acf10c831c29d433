//! How the hybrid integrator continues a path at a hit (DESIGN §5–6, the paper's renderer):
//! the irradiance cache supplies the indirect light of the diffuse lobe, so a diffuse hit
//! whose lookup succeeded ends the path, a glossy hit continues through its glossy lobe
//! only, and delta lobes continue as in `path`. A hit whose lookup missed continues as in
//! `path` (all lobes sampled), so a miss costs samples, never energy.
//!
//! Shade and material must agree on this choice: shade weights light samples with the pdf
//! of the continuation that material then takes (MIS over the strategies that really exist
//! at the vertex).

use crate::bsdf::Bsdf;
use rayflow_scenes::MaterialKind;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Continuation {
    /// Every lobe sampled, as in `path` (also at a cache miss).
    Full,
    /// Only the glossy lobe (the diffuse lobe came from the cache).
    GlossyLobe,
    /// The path ends here (a diffuse hit answered by the cache).
    End,
}

/// The continuation at a hit of `bsdf`; `cache_hit`: the lookup there found valid records.
#[inline]
pub fn continuation(bsdf: &Bsdf, cache_hit: bool) -> Continuation {
    match bsdf.kind {
        MaterialKind::Diffuse if cache_hit => Continuation::End,
        MaterialKind::Glossy if cache_hit => {
            if bsdf.has_glossy_lobe() {
                Continuation::GlossyLobe
            } else {
                Continuation::End
            }
        }
        _ => Continuation::Full,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn bsdf(kind: MaterialKind, ks: f32) -> Bsdf {
        Bsdf {
            kind,
            kd: Vec3::splat(0.5),
            ks: Vec3::splat(ks),
            alpha: 0.2,
            ior: 1.5,
            p_spec: 0.5,
        }
    }

    #[test]
    fn misses_continue_like_path_and_hits_follow_the_lobes() {
        let d = bsdf(MaterialKind::Diffuse, 0.0);
        let g = bsdf(MaterialKind::Glossy, 0.4);
        let g0 = bsdf(MaterialKind::Glossy, 0.0);
        let m = bsdf(MaterialKind::Mirror, 1.0);
        assert_eq!(continuation(&d, true), Continuation::End);
        assert_eq!(continuation(&d, false), Continuation::Full);
        assert_eq!(continuation(&g, true), Continuation::GlossyLobe);
        assert_eq!(continuation(&g, false), Continuation::Full);
        assert_eq!(continuation(&g0, true), Continuation::End);
        assert_eq!(continuation(&m, true), Continuation::Full);
    }

    /// The glossy lobe's sample weight is f_glossy·cos/pdf with the pdf it reports, and
    /// its pdf integrates to at most 1 over the hemisphere (VNDF loses what goes below).
    #[test]
    fn glossy_lobe_sampling_is_consistent() {
        let g = bsdf(MaterialKind::Glossy, 0.6);
        let wo = Vec3::new(0.3, -0.2, 0.93).normalize();
        let n = 64;
        let mut mean_weight = Vec3::ZERO;
        let mut accepted = 0;
        for i in 0..n {
            for j in 0..n {
                let u = [(i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32];
                if let Some(s) = g.sample_glossy_lobe(wo, u) {
                    let f = g.eval_glossy_lobe(wo, s.wi);
                    let pdf = g.glossy_lobe_pdf(wo, s.wi);
                    assert!((pdf - s.pdf).abs() <= 1e-4 * pdf.max(1.0));
                    let w = f * s.wi.z / pdf;
                    assert!((w - s.weight).abs().max_element() <= 1e-4);
                    mean_weight += s.weight;
                    accepted += 1;
                }
            }
        }
        // Albedo of the glossy lobe: below Ks (shadowing-masking loses some), above 0.
        let albedo = mean_weight.x / (n * n) as f32;
        assert!(accepted > n * n / 2);
        assert!(albedo > 0.3 && albedo <= 0.6 + 1e-3, "albedo {albedo}");
        // f = diffuse lobe + glossy lobe.
        let wi = Vec3::new(-0.2, 0.1, 0.97).normalize();
        let sum = g.eval_diffuse_lobe(wo, wi) + g.eval_glossy_lobe(wo, wi);
        assert!((sum - g.eval(wo, wi)).abs().max_element() < 1e-6);
    }
}
