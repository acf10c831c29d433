//! MTL → `Material` (DESIGN §6): kind precedence illum 7 > illum 3/5 > Ks > 0 > diffuse.

use crate::{AlphaMode, Material, MaterialKind, Vec3};

/// Default `Ns` when a material gives none.
pub(crate) const DEFAULT_NS: f32 = 1.0;
/// Default index of refraction for dielectrics without `Ni`.
pub(crate) const DEFAULT_IOR: f32 = 1.5;
/// Albedo of objects without a material.
pub(crate) const DEFAULT_GREY: f32 = 0.8;

impl Material {
    /// Emits light (any `ke` channel > 0).
    pub fn is_emissive(&self) -> bool {
        self.ke.max_element() > 0.0
    }

    /// GGX roughness of a Phong exponent (Walter et al. 2007): sqrt(2/(ns+2)).
    pub fn alpha_from_ns(ns: f32) -> f32 {
        (2.0 / (ns.max(0.0) + 2.0)).sqrt()
    }

    /// A material of the given kind; `alpha` follows from `ns`, a mirror with zero `ks`
    /// gets reflectance 1.
    pub fn new(
        name: impl Into<String>,
        kind: MaterialKind,
        kd: Vec3,
        ks: Vec3,
        ns: f32,
        ke: Vec3,
        ior: f32,
    ) -> Material {
        let ks = if kind == MaterialKind::Mirror && ks.max_element() <= 0.0 {
            Vec3::ONE
        } else {
            ks
        };
        Material {
            name: name.into(),
            kind,
            kd,
            ks,
            ns,
            alpha: Material::alpha_from_ns(ns),
            ke,
            ior,
            kd_texture: None,
            normal_texture: None,
            emissive_texture: None,
            metal_rough: None,
            opacity: 1.0,
            alpha_mode: AlphaMode::Opaque,
        }
    }

    /// This material with `kd` multiplied by texture `t` (None: untextured).
    pub fn with_kd_texture(mut self, t: Option<u32>) -> Material {
        self.kd_texture = t;
        self
    }

    /// This material with shading normals perturbed by normal map `t` (None: none).
    pub fn with_normal_texture(mut self, t: Option<u32>) -> Material {
        self.normal_texture = t;
        self
    }

    /// The textures it reads (base colour, normal map, emission, metallic-roughness).
    pub fn textures(&self) -> impl Iterator<Item = u32> {
        [
            self.kd_texture,
            self.normal_texture,
            self.emissive_texture,
            self.metal_rough.map(|t| t.texture),
        ]
        .into_iter()
        .flatten()
    }

    /// Every texture index it holds moved by `offset` (its scene's textures appended after
    /// `offset` others).
    pub fn offset_textures(&mut self, offset: u32) {
        for t in [
            &mut self.kd_texture,
            &mut self.normal_texture,
            &mut self.emissive_texture,
        ] {
            *t = t.map(|t| t + offset);
        }
        if let Some(mr) = &mut self.metal_rough {
            mr.texture += offset;
        }
    }

    /// A Lambert material.
    pub fn diffuse(name: impl Into<String>, kd: Vec3) -> Material {
        Material::new(
            name,
            MaterialKind::Diffuse,
            kd,
            Vec3::ZERO,
            DEFAULT_NS,
            Vec3::ZERO,
            DEFAULT_IOR,
        )
    }

    /// The grey (Kd 0.8) given to objects without a material.
    pub fn default_grey() -> Material {
        Material::diffuse("default", Vec3::splat(DEFAULT_GREY))
    }
}

/// The kind an MTL material gets from its `illum` and `Ks`.
pub(crate) fn derive_kind(illum: Option<u8>, ks: Vec3) -> MaterialKind {
    match illum {
        Some(7) => MaterialKind::Dielectric,
        Some(3) | Some(5) => MaterialKind::Mirror,
        _ if ks.max_element() > 0.0 => MaterialKind::Glossy,
        _ => MaterialKind::Diffuse,
    }
}

/// The `illum` a kind stands for (so an override that changes `ks` keeps a mirror a mirror).
pub(crate) fn kind_illum(kind: MaterialKind) -> Option<u8> {
    match kind {
        MaterialKind::Dielectric => Some(7),
        MaterialKind::Mirror => Some(3),
        _ => None,
    }
}

/// Albedo when `Kd` is absent: grey for a material that says nothing else, black otherwise.
pub(crate) fn default_kd(has_ks: bool, has_ke: bool) -> Vec3 {
    if has_ks || has_ke {
        Vec3::ZERO
    } else {
        Vec3::splat(DEFAULT_GREY)
    }
}

pub(crate) fn from_tobj(m: &tobj::Material) -> Material {
    let v = |a: Option<[f32; 3]>| a.map(Vec3::from_array);
    let ks = v(m.specular).unwrap_or(Vec3::ZERO);
    let ke = v(m.emissive).unwrap_or(Vec3::ZERO);
    let kd = v(m.diffuse).unwrap_or_else(|| default_kd(m.specular.is_some(), m.emissive.is_some()));
    let kind = derive_kind(m.illumination_model, ks);
    let ns = m.shininess.unwrap_or(DEFAULT_NS);
    let ior = m.optical_density.unwrap_or(DEFAULT_IOR);
    Material::new(m.name.clone(), kind, kd, ks, ns, ke, ior)
}
