// bsdf: Lambert, glossy (Kd/pi + Ks GGX, Smith G, no Fresnel, VNDF sampling), mirror and
// dielectric in the local shading frame (mirrors bsdf.rs; the material table holds
// Bsdf::from_material's values).
// #import scene
// #import frame

// eta: the relative index of refraction n_t / n_i the direction crosses into, 1 for every
// reflection (bsdf.rs BsdfSample).
struct BsdfSample {
    ok: bool,
    wi: vec3<f32>,
    weight: vec3<f32>,
    pdf: f32,
    delta: bool,
    eta: f32,
}

fn bsdf_is_delta(m: GpuMaterial) -> bool {
    return m.kind == MAT_MIRROR || m.kind == MAT_DIELECTRIC;
}

fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = sqrt(1.0 - sin2_t);
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    return 0.5 * (rs * rs + rp * rp);
}

fn ggx_d(h: vec3<f32>, alpha: f32) -> f32 {
    if h.z <= 0.0 {
        return 0.0;
    }
    let a2 = alpha * alpha;
    let c2 = h.z * h.z;
    let d = c2 * (a2 - 1.0) + 1.0;
    return a2 / (PI * d * d);
}

fn smith_g1(w: vec3<f32>, alpha: f32) -> f32 {
    let c2 = w.z * w.z;
    if c2 <= 0.0 {
        return 0.0;
    }
    let tan2 = max((1.0 - c2) / c2, 0.0);
    return 2.0 / (1.0 + sqrt(1.0 + alpha * alpha * tan2));
}

fn ggx_reflection(wo: vec3<f32>, wi: vec3<f32>, alpha: f32) -> f32 {
    let h0 = wo + wi;
    if dot3(h0, h0) == 0.0 {
        return 0.0;
    }
    let h = normalize3(h0);
    return ggx_d(h, alpha) * smith_g1(wo, alpha) * smith_g1(wi, alpha) / (4.0 * wo.z * wi.z);
}

fn ggx_reflection_pdf(wo: vec3<f32>, wi: vec3<f32>, alpha: f32) -> f32 {
    let h0 = wo + wi;
    if dot3(h0, h0) == 0.0 {
        return 0.0;
    }
    let h = normalize3(h0);
    return smith_g1(wo, alpha) * ggx_d(h, alpha) / (4.0 * wo.z);
}

// Heitz 2018, sampling the distribution of visible normals.
fn sample_ggx_vndf(wo: vec3<f32>, alpha: f32, u: vec2<f32>) -> vec3<f32> {
    let vh = normalize3(vec3<f32>(alpha * wo.x, alpha * wo.y, wo.z));
    let lensq = vh.x * vh.x + vh.y * vh.y;
    var t1 = vec3<f32>(1.0, 0.0, 0.0);
    if lensq > 0.0 {
        t1 = vec3<f32>(-vh.y, vh.x, 0.0) / sqrt(lensq);
    }
    let t2 = cross3(vh, t1);
    let r = sqrt(u.x);
    let phi = 2.0 * PI * u.y;
    let p1 = r * cos(phi);
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * sqrt(max(1.0 - p1 * p1, 0.0)) + s * r * sin(phi);
    let nh = t1 * p1 + t2 * p2 + vh * sqrt(max(1.0 - p1 * p1 - p2 * p2, 0.0));
    return normalize3(vec3<f32>(alpha * nh.x, alpha * nh.y, max(nh.z, 1e-6)));
}

fn bsdf_eval(m: GpuMaterial, wo: vec3<f32>, wi: vec3<f32>) -> vec3<f32> {
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return vec3<f32>(0.0);
    }
    if m.kind == MAT_DIFFUSE {
        return m.kd * FRAC_1_PI;
    }
    if m.kind == MAT_GLOSSY {
        return m.kd * FRAC_1_PI + m.ks * ggx_reflection(wo, wi, m.alpha);
    }
    return vec3<f32>(0.0);
}

fn bsdf_pdf(m: GpuMaterial, wo: vec3<f32>, wi: vec3<f32>) -> f32 {
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return 0.0;
    }
    if m.kind == MAT_DIFFUSE {
        return wi.z * FRAC_1_PI;
    }
    if m.kind == MAT_GLOSSY {
        return (1.0 - m.p_spec) * wi.z * FRAC_1_PI + m.p_spec * ggx_reflection_pdf(wo, wi, m.alpha);
    }
    return 0.0;
}

fn bsdf_sample(m: GpuMaterial, wo: vec3<f32>, u_lobe: f32, u: vec2<f32>) -> BsdfSample {
    var out: BsdfSample;
    out.ok = false;
    out.delta = false;
    out.pdf = 0.0;
    out.eta = 1.0;
    if m.kind == MAT_DIFFUSE {
        if wo.z <= 0.0 {
            return out;
        }
        let wi = cosine_hemisphere(u);
        if wi.z <= 0.0 {
            return out;
        }
        return BsdfSample(true, wi, m.kd, wi.z * FRAC_1_PI, false, 1.0);
    }
    if m.kind == MAT_GLOSSY {
        if wo.z <= 0.0 {
            return out;
        }
        var wi: vec3<f32>;
        if u_lobe < m.p_spec {
            let h = sample_ggx_vndf(wo, m.alpha, u);
            wi = 2.0 * dot3(wo, h) * h - wo;
        } else {
            wi = cosine_hemisphere(u);
        }
        if wi.z <= 0.0 {
            return out;
        }
        let pdf = bsdf_pdf(m, wo, wi);
        if pdf <= 0.0 {
            return out;
        }
        let f = bsdf_eval(m, wo, wi);
        return BsdfSample(true, wi, f * (wi.z / pdf), pdf, false, 1.0);
    }
    if m.kind == MAT_MIRROR {
        if wo.z <= 0.0 {
            return out;
        }
        var r = vec3<f32>(1.0);
        if max_element3(m.ks) > 0.0 {
            r = m.ks;
        }
        return BsdfSample(true, vec3<f32>(-wo.x, -wo.y, wo.z), r, 0.0, true, 1.0);
    }
    // Dielectric: entering when wo is on the normal's side.
    let entering = wo.z > 0.0;
    let eta = select(1.0 / m.ior, m.ior, entering);
    let cos_o = abs(wo.z);
    let f = fresnel_dielectric(cos_o, eta);
    let n = select(vec3<f32>(0.0, 0.0, -1.0), vec3<f32>(0.0, 0.0, 1.0), entering);
    if u_lobe < f {
        return BsdfSample(true, vec3<f32>(-wo.x, -wo.y, wo.z), vec3<f32>(1.0), 0.0, true, 1.0);
    }
    let sin2_t = (1.0 - cos_o * cos_o) / (eta * eta);
    if sin2_t >= 1.0 {
        return out;
    }
    let cos_t = sqrt(1.0 - sin2_t);
    let wi = -wo / eta + n * (cos_o / eta - cos_t);
    return BsdfSample(true, normalize3(wi), vec3<f32>(1.0 / (eta * eta)), 0.0, true, eta);
}

// The lobes of a glossy BSDF apart, for the hybrid integrator (mirrors bsdf.rs
// eval_diffuse_lobe, eval_glossy_lobe, has_glossy_lobe, glossy_lobe_pdf, sample_glossy_lobe):
// the cache covers the diffuse lobe, the path continues through the glossy one.
fn bsdf_eval_diffuse_lobe(m: GpuMaterial, wo: vec3<f32>, wi: vec3<f32>) -> vec3<f32> {
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return vec3<f32>(0.0);
    }
    if m.kind == MAT_DIFFUSE || m.kind == MAT_GLOSSY {
        return m.kd * FRAC_1_PI;
    }
    return vec3<f32>(0.0);
}

fn bsdf_eval_glossy_lobe(m: GpuMaterial, wo: vec3<f32>, wi: vec3<f32>) -> vec3<f32> {
    if m.kind != MAT_GLOSSY || wo.z <= 0.0 || wi.z <= 0.0 {
        return vec3<f32>(0.0);
    }
    return m.ks * ggx_reflection(wo, wi, m.alpha);
}

fn bsdf_has_glossy_lobe(m: GpuMaterial) -> bool {
    return m.kind == MAT_GLOSSY && max_element3(m.ks) > 0.0;
}

fn bsdf_glossy_lobe_pdf(m: GpuMaterial, wo: vec3<f32>, wi: vec3<f32>) -> f32 {
    if !bsdf_has_glossy_lobe(m) || wo.z <= 0.0 || wi.z <= 0.0 {
        return 0.0;
    }
    return ggx_reflection_pdf(wo, wi, m.alpha);
}

fn bsdf_sample_glossy_lobe(m: GpuMaterial, wo: vec3<f32>, u: vec2<f32>) -> BsdfSample {
    var out: BsdfSample;
    out.ok = false;
    out.delta = false;
    out.pdf = 0.0;
    out.eta = 1.0;
    if !bsdf_has_glossy_lobe(m) || wo.z <= 0.0 {
        return out;
    }
    let h = sample_ggx_vndf(wo, m.alpha, u);
    let wi = 2.0 * dot3(wo, h) * h - wo;
    if wi.z <= 0.0 {
        return out;
    }
    let pdf = bsdf_glossy_lobe_pdf(m, wo, wi);
    if pdf <= 0.0 {
        return out;
    }
    return BsdfSample(true, wi, bsdf_eval_glossy_lobe(m, wo, wi) * (wi.z / pdf), pdf, false, 1.0);
}

// The hybrid continuation (mirrors kernels/src/hybrid.rs `continuation`): a diffuse hit the
// cache answered ends the path, a glossy one continues through its glossy lobe (or ends
// without one), everything else (and every miss) samples all lobes as `path` does.
const CONT_FULL: u32 = 0u;
const CONT_GLOSSY_LOBE: u32 = 1u;
const CONT_END: u32 = 2u;

fn hybrid_continuation(m: GpuMaterial, cache_hit: bool) -> u32 {
    if cache_hit && m.kind == MAT_DIFFUSE {
        return CONT_END;
    }
    if cache_hit && m.kind == MAT_GLOSSY {
        return select(CONT_END, CONT_GLOSSY_LOBE, bsdf_has_glossy_lobe(m));
    }
    return CONT_FULL;
}
