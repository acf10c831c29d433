//! `Scene::validate`.

use crate::{Scene, SceneError, Vec3};

fn finite3(v: Vec3) -> bool {
    v.is_finite()
}

pub(crate) fn validate(s: &Scene) -> Result<(), SceneError> {
    let bad = |msg: String| {
        Err(SceneError::Invalid {
            scene: s.name.clone(),
            msg,
        })
    };
    let g = &s.geometry;
    let c = &s.camera;

    if s.width == 0 || s.height == 0 {
        return bad(format!("film size {}x{} is empty", s.width, s.height));
    }
    if !(finite3(c.eye) && finite3(c.target) && finite3(c.up)) {
        return bad("camera eye, target and up must be finite".into());
    }
    let forward = c.target - c.eye;
    if forward.length_squared() == 0.0 || forward.normalize().cross(c.up).length_squared() < 1e-12 {
        return bad("camera target equals eye, or up is parallel to the view direction".into());
    }
    if !(c.vfov_deg > 0.0 && c.vfov_deg < 180.0) {
        return bad(format!(
            "camera vfov {} must be in (0, 180) degrees",
            c.vfov_deg
        ));
    }
    let [open, close] = c.shutter;
    if !(open.is_finite() && close.is_finite() && close >= open) {
        return bad(format!(
            "camera shutter [{open}, {close}] must be finite with close >= open"
        ));
    }
    if !(c.aperture >= 0.0 && c.aperture.is_finite()) {
        return bad(format!(
            "camera aperture {} must be finite and >= 0",
            c.aperture
        ));
    }
    if !(c.focus_distance > 0.0 && c.focus_distance.is_finite()) {
        return bad(format!(
            "camera focus distance {} must be finite and > 0",
            c.focus_distance
        ));
    }
    if !(c.shutter[0].is_finite() && c.shutter[1].is_finite() && c.shutter[0] <= c.shutter[1]) {
        return bad(format!(
            "camera shutter {:?} must be finite with open <= close",
            c.shutter
        ));
    }

    if g.triangles.is_empty() {
        return bad("scene has no triangles".into());
    }
    if let Some(i) = g.positions.iter().position(|p| !finite3(*p)) {
        return bad(format!("vertex {i} is not finite: {:?}", g.positions[i]));
    }
    if !g.normals.is_empty() {
        if g.normals.len() != g.positions.len() {
            return bad(format!(
                "{} normals for {} vertices",
                g.normals.len(),
                g.positions.len()
            ));
        }
        if let Some(i) = g.normals.iter().position(|n| !finite3(*n)) {
            return bad(format!("normal {i} is not finite: {:?}", g.normals[i]));
        }
    }
    if !g.uvs.is_empty() && g.uvs.len() != g.positions.len() {
        return bad(format!(
            "{} texture coordinates for {} vertices",
            g.uvs.len(),
            g.positions.len()
        ));
    }
    let nt = g.triangles.len();
    if g.tri_material.len() != nt || g.tri_object.len() != nt {
        return bad(format!(
            "{nt} triangles but {} material ids and {} object ids",
            g.tri_material.len(),
            g.tri_object.len()
        ));
    }
    let nv = g.positions.len();
    for (i, t) in g.triangles.iter().enumerate() {
        if t.iter().any(|&v| v as usize >= nv) {
            return bad(format!("triangle {i} {t:?} indexes past {nv} vertices"));
        }
        if g.tri_material[i] as usize >= s.materials.len() {
            return bad(format!(
                "triangle {i} has material {} of {}",
                g.tri_material[i],
                s.materials.len()
            ));
        }
        if g.tri_object[i] as usize >= s.objects.len() {
            return bad(format!(
                "triangle {i} has object {} of {}",
                g.tri_object[i],
                s.objects.len()
            ));
        }
    }
    for m in &s.materials {
        let ok_color = |v: Vec3| finite3(v) && v.min_element() >= 0.0;
        if !(ok_color(m.kd) && ok_color(m.ks) && ok_color(m.ke)) {
            return bad(format!(
                "material '{}': kd, ks, ke must be finite and >= 0",
                m.name
            ));
        }
        if !(m.ns >= 0.0 && m.ns.is_finite() && m.alpha > 0.0 && m.alpha.is_finite()) {
            return bad(format!(
                "material '{}': ns {} / alpha {} out of range",
                m.name, m.ns, m.alpha
            ));
        }
        if let Some(t) = m.textures().find(|&t| t as usize >= s.textures.len()) {
            return bad(format!(
                "material '{}': texture {t} of {}",
                m.name,
                s.textures.len()
            ));
        }
        if !(m.ior > 0.0 && m.ior.is_finite()) {
            return bad(format!(
                "material '{}': ior {} must be finite and > 0",
                m.name, m.ior
            ));
        }
    }
    for (i, l) in s.point_lights.iter().enumerate() {
        if !(finite3(l.position) && finite3(l.intensity) && l.intensity.min_element() >= 0.0) {
            return bad(format!(
                "point light {i} must have a finite position and a finite intensity >= 0"
            ));
        }
    }
    let unit = |d: Vec3| finite3(d) && (d.length() - 1.0).abs() < 1e-4;
    for (i, l) in s.spot_lights.iter().enumerate() {
        if !(finite3(l.position) && finite3(l.intensity) && l.intensity.min_element() >= 0.0) {
            return bad(format!(
                "spot light {i} must have a finite position and a finite intensity >= 0"
            ));
        }
        if !unit(l.direction) {
            return bad(format!("spot light {i}: direction must be a unit vector"));
        }
        if let Err(why) = spot_cone(l.inner_angle, l.outer_angle) {
            return bad(format!(
                "spot light {i}: inner angle {} rad, outer angle {} rad: {why}",
                l.inner_angle, l.outer_angle
            ));
        }
    }
    for (i, l) in s.directional_lights.iter().enumerate() {
        if !(finite3(l.irradiance) && l.irradiance.min_element() >= 0.0) {
            return bad(format!(
                "directional light {i} must have a finite irradiance >= 0"
            ));
        }
        if !unit(l.direction) {
            return bad(format!(
                "directional light {i}: direction must be a unit vector"
            ));
        }
    }
    Ok(())
}

/// A spot light's cone in radians: 0 ≤ inner ≤ outer ≤ π/2 and outer > 0 (glTF's range,
/// with inner = outer allowed: a hard-edged cone).
pub(crate) fn spot_cone(inner: f32, outer: f32) -> Result<(), &'static str> {
    if !(inner.is_finite() && outer.is_finite()) {
        Err("the cone angles must be finite")
    } else if !(outer > 0.0 && outer <= std::f32::consts::FRAC_PI_2 * (1.0 + 1e-6)) {
        Err("the outer angle must be in (0, 90] degrees")
    } else if inner < 0.0 {
        Err("the inner angle must be >= 0")
    } else if inner > outer {
        Err("the inner angle must not exceed the outer angle")
    } else {
        Ok(())
    }
}
