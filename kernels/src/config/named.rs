//! Keys whose value is one of a fixed set of names. Each such type implements [`Named`]:
//! its names (the first one is the name written back), the variant key it is the value
//! of, and a case-insensitive parse. One serde adapter reads and writes every such type,
//! so a wrong value is an error that gives the value and the accepted names.
//!
//! The renderer's own choices are declared here with [`named_enum!`]; the framework's and
//! the libraries' enums that a key selects directly (the executor's work distribution, the
//! cache's lookup structure) get their names by a `Named` impl here, so neither crate
//! learns the variant's spelling.

use rayflow_gi::cache::LookupKind;
use rayflow_pipeline::WorkDistribution;

/// A type whose values a variant key names.
pub trait Named: Sized + Copy + 'static {
    /// The dotted variant key, for messages.
    const KEY: &'static str;
    /// Every value, in the order they are listed to users.
    fn all() -> &'static [Self];
    /// The canonical name (what a variant is written back with).
    fn name(self) -> &'static str;
    /// Other spellings accepted for the value.
    fn aliases(self) -> &'static [&'static str] {
        &[]
    }

    /// The value with this name or alias, ignoring case and surrounding space.
    fn parse(s: &str) -> Option<Self> {
        let s = s.trim();
        Self::all().iter().copied().find(|v| {
            v.name().eq_ignore_ascii_case(s)
                || v.aliases().iter().any(|a| a.eq_ignore_ascii_case(s))
        })
    }

    /// The canonical names, comma-separated (for help texts and errors).
    fn list() -> String {
        Self::all()
            .iter()
            .map(|v| v.name())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// [`parse`](Self::parse), or the error that names the value and the accepted names.
    fn parse_or_err(s: &str) -> Result<Self, String> {
        Self::parse(s).ok_or_else(|| unknown::<Self>(s))
    }
}

/// "unknown value 'x' (accepted: a, b, c)".
pub fn unknown<T: Named>(s: &str) -> String {
    format!("unknown value '{s}' (accepted: {})", T::list())
}

/// serde adapter for fields of a [`Named`] type (`#[serde(with = "named")]`); the types
/// declared with [`named_enum!`] implement `Serialize` and `Deserialize` through it.
pub mod serde_named {
    use super::Named;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: Named, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(v.name())
    }

    pub fn deserialize<'de, T: Named, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
        let s = String::deserialize(d).map_err(|_| {
            serde::de::Error::custom(format!("expected a name (accepted: {})", T::list()))
        })?;
        T::parse_or_err(&s).map_err(serde::de::Error::custom)
    }
}

/// Declare an enum whose values a variant key names: `Named`, `Display`, `FromStr`,
/// `Serialize`, `Deserialize`, and `Default` (the variant marked `#[default]`).
///
/// ```ignore
/// named_enum! {
///     /// doc
///     pub enum Backend: "backend" {
///         #[default]
///         Cpu = "cpu",
///         Gpu = "gpu" | "vulkan",
///     }
/// }
/// ```
#[macro_export]
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident : $key:literal {
            $(
                $(#[$vmeta:meta])*
                $var:ident = $first:literal $(| $alias:literal)*
            ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
        $vis enum $name {
            $( $(#[$vmeta])* $var, )+
        }

        impl $crate::config::Named for $name {
            const KEY: &'static str = $key;
            fn all() -> &'static [Self] {
                &[ $( $name::$var, )+ ]
            }
            fn name(self) -> &'static str {
                match self {
                    $( $name::$var => $first, )+
                }
            }
            fn aliases(self) -> &'static [&'static str] {
                match self {
                    $( $name::$var => &[$($alias),*], )+
                }
            }
        }

        impl $name {
            /// Every value, in the order they are listed to users.
            pub const ALL: &'static [$name] = &[ $( $name::$var, )+ ];

            /// The canonical name (the variant's spelling).
            pub fn name(self) -> &'static str {
                <Self as $crate::config::Named>::name(self)
            }

            /// The value with this name or alias, ignoring case.
            pub fn parse(s: &str) -> Option<Self> {
                <Self as $crate::config::Named>::parse(s)
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                <Self as $crate::config::Named>::parse_or_err(s)
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                $crate::config::serde_named::serialize(self, s)
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                $crate::config::serde_named::deserialize(d)
            }
        }
    };
}

named_enum! {
    /// What a render computes (`integrator`).
    pub enum Integrator: "integrator" {
        /// Unbiased path tracing.
        #[default]
        Path = "path",
        /// Emission and direct light at the first hit.
        Direct = "direct",
        /// Direct light plus the irradiance cache at the first hit.
        DirectCache = "direct+cache",
        /// The irradiance cache for diffuse indirect light, path tracing for the rest.
        Hybrid = "hybrid",
    }
}

impl Integrator {
    /// Whether the integrator builds an irradiance cache before it renders.
    pub fn has_cache(self) -> bool {
        matches!(self, Integrator::DirectCache | Integrator::Hybrid)
    }
}

named_enum! {
    /// Where a render runs (`backend`).
    pub enum Backend: "backend" {
        #[default]
        Cpu = "cpu",
        /// Any Vulkan adapter, software ones included.
        Gpu = "gpu",
        /// A hardware GPU when there is one, else the CPU.
        Auto = "auto",
    }
}

named_enum! {
    /// How traverse and intersect share the ray tracing (`traversal.scheme`).
    pub enum TraversalScheme: "traversal.scheme" {
        /// The paper's uber-kernel: traversal and triangle tests in one kernel.
        #[default]
        Fused = "fused",
        /// traverse writes candidate leaves, intersect consumes them.
        Split = "split",
    }
}

named_enum! {
    /// The sampler (`sampler.kind`).
    pub enum SamplerKind: "sampler.kind" {
        /// Owen-scrambled Sobol (Burley 2020), per-pixel scramble: a path's sets of four
        /// dimensions are consecutive dimensions of one sequence.
        #[default]
        Sobol = "sobol",
        /// Owen-scrambled Sobol with padding: every set of four dimensions draws the
        /// sequence's first four under its own seed, a bounce's 2D point the (0,2) pair.
        /// Better stratified at tens of samples, worse at a thousand
        /// (docs/conformance.md).
        PaddedSobol = "padded-sobol",
        /// Independent uniform random numbers from a counter-based hash.
        Independent = "independent",
    }
}

named_enum! {
    /// How light sampling picks the light of a sample (`lights.sampler`).
    pub enum LightSamplerKind: "lights.sampler" {
        /// By power, from one global CDF (the shading point is ignored).
        Power = "power",
        /// By importance at the shading point and its normal, descending a light BVH
        /// (pbrt-v4's `BVHLightSampler`): near lights facing the point are picked more often.
        /// The default, as in pbrt-v4: with many lights it halves the error at equal samples
        /// (Conference room `path` 1.13e-2 → 6.0e-3, `hybrid` 7.9e-3 → 2.7e-3, 250×169,
        /// 16 spp) and with one light it matches power; only where the receivers lie on a
        /// tessellated emitter (the furnace) does power's area sampling do better.
        #[default]
        Bvh = "bvh",
    }
}

named_enum! {
    /// The adaptive tiles' convergence test (`adaptive.criterion`): `odd-even`, the paper's
    /// largest |odd mean − even mean| over the tile's pixels; `normalised`, the tile mean of
    /// |I − A| / √I (Dammertz et al. 2010).
    pub enum ConvergenceCriterion: "adaptive.criterion" {
        #[default]
        OddEven = "odd-even",
        Normalised = "normalised",
    }
}

impl Named for WorkDistribution {
    const KEY: &'static str = "traversal.distribution";
    fn all() -> &'static [Self] {
        &[
            WorkDistribution::Plain,
            WorkDistribution::PersistentStatic,
            WorkDistribution::PersistentAtomic,
        ]
    }
    fn name(self) -> &'static str {
        match self {
            WorkDistribution::Plain => "plain",
            WorkDistribution::PersistentStatic => "persistent-static",
            WorkDistribution::PersistentAtomic => "persistent-atomic",
        }
    }
}

impl Named for LookupKind {
    const KEY: &'static str = "cache.lookup";
    fn all() -> &'static [Self] {
        &LookupKind::ALL
    }
    fn name(self) -> &'static str {
        LookupKind::name(self)
    }
}
