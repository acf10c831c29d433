//! `[[instance]]` tables of TOML scene files: placements of `prototype = true` meshes, each
//! with a pose at shutter open and, for a moving instance, an `[instance.close]` pose at
//! shutter close (translation and scale interpolate linearly, rotation by slerp along the
//! shorter arc).
//!
//! ```toml
//! [[mesh]]
//! shape = "sphere"
//! radius = 1
//! name = "ball"
//! prototype = true          # placed only by [[instance]] tables
//! [[instance]]
//! mesh = "ball"
//! name = "ball0"            # optional
//! translate = [0, 1, 0]     # the pose at shutter open: translate, rotate | rotate_y_deg,
//! scale = 0.5               #   scale (scalar or per axis, > 0)
//! [instance.close]          # optional: the pose at shutter close (keys default to open's)
//! translate = [2, 1, 0]
//! ```

use std::collections::HashMap;
use std::ops::Range;

use glam::Quat;
use serde::Deserialize;
use toml::Spanned;

use crate::toml_scene::{v3, Ctx, Scale};
use crate::{Geometry, Instance, Material, Pose, SceneError, Vec3};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct InstanceSpec {
    mesh: String,
    name: Option<String>,
    // the pose at shutter open
    translate: Option<[f32; 3]>,
    rotate_y_deg: Option<f32>,
    rotate: Option<[f32; 3]>,
    scale: Option<Scale>,
    close: Option<PoseSpec>,
}

impl InstanceSpec {
    fn open(&self) -> PoseSpec {
        PoseSpec {
            translate: self.translate,
            rotate_y_deg: self.rotate_y_deg,
            rotate: self.rotate,
            scale: self.scale.clone(),
        }
    }
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct PoseSpec {
    translate: Option<[f32; 3]>,
    rotate_y_deg: Option<f32>,
    rotate: Option<[f32; 3]>,
    scale: Option<Scale>,
}

/// A prototype mesh: its geometry in its own space, scene material and object ids.
struct Prototype {
    geometry: Geometry,
    /// Index into `Instancing::meshes` once an instance uses it.
    mesh: Option<u32>,
}

/// The prototype meshes of a scene file, by name.
#[derive(Default)]
pub(crate) struct Prototypes {
    by_name: HashMap<String, Prototype>,
}

impl Prototypes {
    pub(crate) fn add(
        &mut self,
        ctx: &Ctx,
        span: &Range<usize>,
        name: Option<&str>,
        geometry: Geometry,
    ) -> Result<(), SceneError> {
        let Some(name) = name else {
            return Err(ctx.err(
                span,
                "a prototype mesh needs a name (instances refer to it)",
            ));
        };
        if !geometry.instancing.is_empty() {
            return Err(ctx.err(span, "a prototype mesh cannot itself hold instances"));
        }
        let prototype = Prototype {
            geometry,
            mesh: None,
        };
        if self.by_name.insert(name.to_string(), prototype).is_some() {
            return Err(ctx.err(span, format!("two prototype meshes are named '{name}'")));
        }
        Ok(())
    }

    fn names(&self) -> String {
        let mut names: Vec<&str> = self.by_name.keys().map(String::as_str).collect();
        names.sort_unstable();
        if names.is_empty() {
            "none: mark a named [[mesh]] with prototype = true".into()
        } else {
            names.join(", ")
        }
    }
}

fn rotation(ctx: &Ctx, span: &Range<usize>, p: &PoseSpec) -> Result<Option<Quat>, SceneError> {
    Ok(match (p.rotate, p.rotate_y_deg) {
        (Some(_), Some(_)) => {
            return Err(ctx.err(span, "give either rotate or rotate_y_deg, not both"))
        }
        // x first, then y, then z (as a [[mesh]]'s rotate).
        (Some([ax, ay, az]), None) => Some(
            Quat::from_rotation_z(az.to_radians())
                * Quat::from_rotation_y(ay.to_radians())
                * Quat::from_rotation_x(ax.to_radians()),
        ),
        (None, Some(y)) => Some(Quat::from_rotation_y(y.to_radians())),
        (None, None) => None,
    })
}

/// `spec`'s pose, keys it does not give taken from `base`.
fn pose_of(
    ctx: &Ctx,
    span: &Range<usize>,
    what: &str,
    spec: &PoseSpec,
    base: Pose,
) -> Result<Pose, SceneError> {
    let scale = match &spec.scale {
        None => base.scale,
        Some(Scale::Uniform(s)) => Vec3::splat(*s),
        Some(Scale::Axes(a)) => v3(*a),
    };
    let pose = Pose {
        translate: spec.translate.map(v3).unwrap_or(base.translate),
        rotate: rotation(ctx, span, spec)?.unwrap_or(base.rotate),
        scale,
    };
    if !pose.is_finite() {
        return Err(ctx.err(span, format!("{what}: transform is not finite")));
    }
    if !scale.cmpgt(Vec3::ZERO).all() {
        return Err(ctx.err(
            span,
            format!("{what}: scale must be > 0 on every axis (instances do not mirror)"),
        ));
    }
    Ok(pose)
}

/// Place every instance: its triangles flattened at the open pose go into `geometry`, its
/// local mesh and poses into `geometry.instancing`.
pub(crate) fn place_instances(
    ctx: &Ctx,
    specs: &[Spanned<InstanceSpec>],
    prototypes: &mut Prototypes,
    geometry: &mut Geometry,
) -> Result<(), SceneError> {
    for (i, spec) in specs.iter().enumerate() {
        let (s, span) = (spec.get_ref(), spec.span());
        let name = s.name.clone().unwrap_or_else(|| format!("{}#{i}", s.mesh));
        let what = format!("instance '{name}'");
        let open = pose_of(ctx, &span, &what, &s.open(), Pose::IDENTITY)?;
        let close = match &s.close {
            Some(c) => pose_of(ctx, &span, &format!("{what} (close)"), c, open)?,
            None => open,
        };
        let names = prototypes.names();
        let Some(proto) = prototypes.by_name.get_mut(&s.mesh) else {
            return Err(ctx.err(
                &span,
                format!(
                    "{what}: unknown mesh '{}' (prototype meshes: {names})",
                    s.mesh
                ),
            ));
        };
        let mesh = *proto.mesh.get_or_insert_with(|| {
            geometry.instancing.meshes.push(proto.geometry.clone());
            (geometry.instancing.meshes.len() - 1) as u32
        });
        let mut world = proto.geometry.clone();
        if open != Pose::IDENTITY {
            // (An identity pose copies the mesh bit for bit: no renormalised normals.)
            world.transform(open.matrix());
        }
        let first_prim = geometry.triangles.len() as u32;
        geometry.append(world, 0, 0);
        geometry.instancing.instances.push(Instance {
            name,
            mesh,
            first_prim,
            open,
            close,
        });
    }
    Ok(())
}

/// Light sampling sees the flattened (shutter-open) triangles only, so a moving instance
/// may not emit.
pub(crate) fn check_moving_emitters(
    ctx: &Ctx,
    specs: &[Spanned<InstanceSpec>],
    geometry: &Geometry,
    materials: &[Material],
) -> Result<(), SceneError> {
    for (inst, spec) in geometry.instancing.instances.iter().zip(specs) {
        let mesh = &geometry.instancing.meshes[inst.mesh as usize];
        let emits = mesh
            .tri_material
            .iter()
            .any(|&m| materials[m as usize].is_emissive());
        if inst.is_moving() && emits {
            return Err(ctx.err(
                &spec.span(),
                format!(
                    "instance '{}' moves and its mesh emits light: moving emitters are not \
                     supported (lights are sampled at rest)",
                    inst.name
                ),
            ));
        }
    }
    Ok(())
}
