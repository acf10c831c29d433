// lights: emissive triangles and point lights chosen by power from one CDF (mirrors
// lights.rs; the table is built by kernels/src/gpu/upload.rs exactly as LightSampler::new).
// #import scene
// #import frame

struct LightSample {
    ok: bool,
    wi: vec3<f32>,
    dist: f32,
    radiance: vec3<f32>,
    // Solid-angle pdf with the selection probability; 0 for a delta light.
    pdf: f32,
    point: vec3<f32>,
    delta: bool,
}

// partition_point(|c| c <= u), clamped to the last light.
fn light_select(u: f32) -> u32 {
    var lo = 0u;
    var hi = scene.num_lights;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if lights[mid].cdf <= u {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return min(lo, scene.num_lights - 1u);
}

fn light_pdf_triangle_hit(tri: u32, dist: f32, cos_light: f32) -> f32 {
    let t = triangles[tri];
    let p = t.light_pmf;
    let area = t.area;
    if p == 0.0 || cos_light <= 0.0 || area <= 0.0 {
        return 0.0;
    }
    return p * dist * dist / (cos_light * area);
}

fn light_sample(p: vec3<f32>, u_sel: f32, u: vec2<f32>) -> LightSample {
    var out: LightSample;
    out.ok = false;
    if scene.num_lights == 0u {
        return out;
    }
    let l = lights[light_select(u_sel)];
    let pmf = l.pmf;
    if l.kind == LIGHT_TRIANGLE {
        let tri = triangles[l.index];
        let a = tri.p0;
        let b = tri.p1;
        let c = tri.p2;
        let bb = uniform_triangle(u);
        let q = a * bb.x + b * bb.y + c * (1.0 - bb.x - bb.y);
        let cr = cross3(b - a, c - a);
        let area = 0.5 * length3(cr);
        let n = normalize3(cr);
        let d = q - p;
        let dist2 = dot3(d, d);
        if dist2 <= 0.0 || area <= 0.0 {
            return out;
        }
        let dist = sqrt(dist2);
        let wi = d / dist;
        let cos_l = -dot3(wi, n);
        if cos_l <= 0.0 {
            return out;
        }
        out.ok = true;
        out.wi = wi;
        out.dist = dist;
        out.radiance = materials[tri.material].ke;
        out.pdf = pmf * dist2 / (cos_l * area);
        out.point = q;
        out.delta = false;
        return out;
    }
    let d = l.position - p;
    let dist2 = dot3(d, d);
    if dist2 <= 0.0 {
        return out;
    }
    let dist = sqrt(dist2);
    out.ok = true;
    out.wi = d / dist;
    out.dist = dist;
    out.radiance = l.intensity / (dist2 * pmf);
    out.pdf = 0.0;
    out.point = l.position;
    out.delta = true;
    return out;
}
