//! The scene file format: serde structs that mirror the TOML, pure data.
//!
//! Every struct denies unknown keys, so a misspelt key is an error with its line and
//! column. Polymorphic objects are internally tagged (`type = "..."`) enums of newtype
//! variants around structs that themselves deny unknown keys (serde's
//! `deny_unknown_fields` is not reliable on the enum itself). Values that must be positive
//! or finite are checked while parsing, so their errors point at the value.
//!
//! A minimal scene:
//! ```toml
//! version = 1
//! [camera]
//! look_from = [0, 1, 5]
//! look_at = [0, 1, 0]
//! [[shapes]]
//! type = "mesh"
//! file = "bunny.obj"
//! ```

use serde::{Deserialize, Deserializer};
use std::collections::BTreeMap;
use toml::Spanned;

/// The current (only) format version.
pub const FORMAT_VERSION: u32 = 1;

/// A whole scene file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneDesc {
    /// Format version; must be [`FORMAT_VERSION`].
    pub version: Spanned<u32>,
    /// Render settings (all optional).
    #[serde(default)]
    pub render: RenderDesc,
    /// The camera.
    pub camera: CameraDesc,
    /// Light from infinitely far away (a constant colour).
    #[serde(default)]
    pub environment: Option<EnvironmentDesc>,
    /// Named materials, referenced by shapes (and overriding MTL materials of that name).
    #[serde(default)]
    pub materials: BTreeMap<String, MaterialDesc>,
    /// The shapes.
    #[serde(default)]
    pub shapes: Vec<ShapeDesc>,
    /// Named groups of shapes placed by `instance` shapes (instancing).
    #[serde(default)]
    pub prototypes: BTreeMap<String, PrototypeDesc>,
}

/// `[prototypes.NAME]`: a group of shapes defined once, in object space, placed by
/// `instance` shapes. Prototypes do not nest (they hold no instances, so no cycles), hold
/// no emitters and no rigid `motion` (the instances carry the motion).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrototypeDesc {
    /// The shapes, written as `[[shapes]]` entries are.
    pub shapes: Vec<ShapeDesc>,
}

/// Which estimator the path tracer uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorKind {
    /// BSDF sampling only; emission is counted where paths hit it.
    Bsdf,
    /// Next-event estimation only; emission is counted by light sampling (and on camera
    /// rays and after specular bounces).
    Nee,
    /// Both, combined with the power heuristic.
    #[default]
    Mis,
}

impl std::str::FromStr for IntegratorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "bsdf" => Ok(IntegratorKind::Bsdf),
            "nee" => Ok(IntegratorKind::Nee),
            "mis" => Ok(IntegratorKind::Mis),
            _ => Err(format!(
                "unknown integrator `{s}` (expected bsdf, nee or mis)"
            )),
        }
    }
}

/// Russian roulette policy.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum RouletteKind {
    /// Never terminate early (only the maximum depth ends paths).
    Off,
    /// Survive with a fixed probability.
    Fixed(f32),
    /// Survive with probability min(max throughput component, cap).
    #[default]
    Throughput,
}

impl std::str::FromStr for RouletteKind {
    type Err = String;
    /// `off`, `throughput`, or a survival probability in (0, 1].
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "off" => Ok(RouletteKind::Off),
            "throughput" => Ok(RouletteKind::Throughput),
            _ => match s.parse::<f32>() {
                Ok(p) if p > 0.0 && p <= 1.0 => Ok(RouletteKind::Fixed(p)),
                _ => Err(format!(
                    "unknown roulette `{s}` (expected off, throughput, or a survival probability in (0, 1])"
                )),
            },
        }
    }
}

impl<'de> Deserialize<'de> for RouletteKind {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Name(String),
            Prob(f64),
        }
        match Raw::deserialize(d)? {
            Raw::Name(s) => s.parse().map_err(serde::de::Error::custom),
            Raw::Prob(p) => p.to_string().parse().map_err(serde::de::Error::custom),
        }
    }
}

/// `[render]`: every key optional; CLI flags override.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderDesc {
    /// Image size `[width, height]` (default 512×512).
    pub resolution: Option<Spanned<[Positive<u32>; 2]>>,
    /// Samples per pixel (default 64).
    pub spp: Option<Positive<u32>>,
    /// Maximum path length in segments, the camera ray included (default 16).
    pub max_depth: Option<Positive<u32>>,
    /// Seed of the sampler (default 0).
    pub seed: Option<u64>,
    /// Estimator (default `mis`).
    pub integrator: Option<IntegratorKind>,
    /// Sample sequence (default `independent`).
    pub sampler: Option<crate::sampler::SamplerKind>,
    /// Russian roulette: `"off"`, `"throughput"` (default), or a survival probability.
    pub roulette: Option<RouletteKind>,
    /// Path segments before Russian roulette may end a path (default 3).
    pub roulette_depth: Option<u32>,
    /// Exposure in stops for PNG output (default 0).
    pub exposure: Option<Finite>,
}

/// `[camera]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDesc {
    /// Eye position.
    pub look_from: Vec3Desc,
    /// Point looked at.
    pub look_at: Vec3Desc,
    /// Up direction (default +y).
    pub up: Option<Vec3Desc>,
    /// Vertical field of view in degrees (default 40).
    pub fov: Option<Spanned<f32>>,
    /// Thin-lens aperture radius (default 0: pinhole).
    pub lens_radius: Option<NonNegative>,
    /// Distance to the plane in focus (default: distance to `look_at`).
    pub focus_distance: Option<Positive<f32>>,
    /// Shutter `[open, close]` in normalised scene time (default `[0, 1]`).
    pub shutter: Option<Spanned<[f32; 2]>>,
    /// Camera motion: placements at equally spaced times over [0, 1]; replaces
    /// `look_from`/`look_at`/`up` when given.
    pub motion: Option<Spanned<Vec<CameraKeyDesc>>>,
}

/// One camera placement of a camera motion.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraKeyDesc {
    /// Eye position.
    pub look_from: Vec3Desc,
    /// Point looked at.
    pub look_at: Vec3Desc,
    /// Up direction (default: the camera's `up`, or +y).
    pub up: Option<Vec3Desc>,
}

/// `[environment]`: constant radiance from every direction.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentDesc {
    /// Radiance (linear RGB).
    pub radiance: ColorDesc,
}

/// The kinds of material.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaterialKind {
    /// Lambertian: `reflectance`.
    Diffuse,
    /// Perfect mirror: `reflectance`.
    Mirror,
    /// GGX conductor: `f0`, `roughness`.
    Conductor,
    /// Diffuse base plus a GGX specular lobe (MTL's `Kd` + `Ks`): `diffuse`, `specular`,
    /// `roughness`.
    Glossy,
    /// Smooth glass: `eta`.
    Dielectric,
}

/// A material definition: `type` says which keys apply (one flat table, so that every
/// error points at its key).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialDesc {
    /// The kind.
    #[serde(rename = "type")]
    pub kind: Spanned<MaterialKind>,
    /// `diffuse`, `mirror`: albedo in [0, 1] (defaults 0.5 and 1).
    pub reflectance: Option<Spanned<Albedo>>,
    /// `conductor`: Schlick F0 in [0, 1] (default 0.9).
    pub f0: Option<Spanned<Albedo>>,
    /// `conductor`, `glossy`: GGX alpha in [0, 1] (default 0.2; 0 is a perfect mirror).
    pub roughness: Option<Spanned<UnitInterval>>,
    /// `glossy`: diffuse albedo (default 0.5).
    pub diffuse: Option<Spanned<Albedo>>,
    /// `glossy`: specular F0 (default 0.04).
    pub specular: Option<Spanned<Albedo>>,
    /// `dielectric`: index of refraction inside over outside (default 1.5).
    pub eta: Option<Spanned<Positive<f32>>>,
}

impl MaterialDesc {
    /// A reflectance key's value, or `default` (grey) when absent.
    pub fn albedo(&self, v: &Option<Spanned<Albedo>>, default: f32) -> crate::math::Rgb {
        v.as_ref().map_or(crate::math::Rgb::splat(default), |a| {
            crate::math::Rgb::from(a.get_ref().0)
        })
    }

    /// The `roughness` key (GGX alpha), or `default`.
    pub fn roughness_or(&self, default: f32) -> f32 {
        self.roughness.as_ref().map_or(default, |r| r.get_ref().0)
    }
}

/// The kinds of shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    /// OBJ file(s) with their MTL materials: `file` or `keys` (+ `key_times`).
    Mesh,
    /// A planar quad: `corners`.
    Quad,
    /// A tessellated sphere: `center`, `radius`, `subdivisions`.
    Sphere,
    /// An instance of a prototype: `prototype`, placed by `transform`, `motion`, or one
    /// instance per line of `transforms_file`.
    Instance,
}

/// A shape: `type` says which geometry keys apply; the rest apply to every kind.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeDesc {
    /// The kind.
    #[serde(rename = "type")]
    pub kind: Spanned<ShapeKind>,
    /// A name for summaries and errors (default: from the file or the kind).
    pub name: Option<String>,
    /// `mesh`: the OBJ file, relative to the scene file.
    pub file: Option<Spanned<String>>,
    /// `mesh`, deformation: OBJ files with the same topology, the key shapes at
    /// `key_times` (default: equally spaced over [0, 1]); replaces `file`.
    pub keys: Option<Spanned<Vec<Spanned<String>>>>,
    /// `mesh`: times of the key shapes, increasing, in [0, 1]; unequal spacing is
    /// resampled onto equal steps.
    pub key_times: Option<Spanned<Vec<f32>>>,
    /// `quad`: corners in order (counter-clockwise seen from the front).
    pub corners: Option<Spanned<[Vec3Desc; 4]>>,
    /// `sphere`: centre.
    pub center: Option<Spanned<Vec3Desc>>,
    /// `sphere`: radius.
    pub radius: Option<Spanned<Positive<f32>>>,
    /// `sphere`: icosphere subdivision level, 0 to 8 (default 4: 5120 triangles).
    pub subdivisions: Option<Spanned<u32>>,
    /// Material name (for meshes: replaces the MTL materials).
    pub material: Option<Spanned<String>>,
    /// Emitted radiance: makes the shape an area light.
    pub emission: Option<ColorDesc>,
    /// Emit from both faces (default: only the front face, by winding or normals).
    #[serde(default)]
    pub two_sided: bool,
    /// Flip the surface orientation (normals and winding).
    #[serde(default)]
    pub flip_normals: bool,
    /// A fixed object-to-world transform.
    pub transform: Option<TransformDesc>,
    /// Rigid motion: transforms at equally spaced times over [0, 1] (replaces
    /// `transform`).
    pub motion: Option<Spanned<Vec<TransformDesc>>>,
    /// The part of the shutter in which the shape exists, `[start, end]` ⊂ [0, 1].
    pub time_range: Option<Spanned<[f32; 2]>>,
    /// `instance`: the name of the prototype placed.
    pub prototype: Option<Spanned<String>>,
    /// `instance`: a file of transforms (relative to the scene file), one instance per
    /// line (format: README, "Instancing"); replaces `transform` and `motion`.
    pub transforms_file: Option<Spanned<String>>,
}

/// A transform: applied as scale, then rotation, then translation.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformDesc {
    /// Translation.
    pub translate: Option<Vec3Desc>,
    /// Rotation `[axis_x, axis_y, axis_z, degrees]`.
    pub rotate: Option<Spanned<[f32; 4]>>,
    /// Uniform (one number) or per-axis scale.
    pub scale: Option<ScaleDesc>,
}

/// A uniform or per-axis scale.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum ScaleDesc {
    /// The same on every axis.
    Uniform(f32),
    /// Per axis.
    Axes([f32; 3]),
}

/// Three finite numbers.
pub type Vec3Desc = Finite3;

/// Linear RGB, each component finite and ≥ 0.
pub type ColorDesc = NonNegative3;

// --- validated values: their errors carry the value's position ---

macro_rules! validated {
    ($(#[$m:meta])* $name:ident($t:ty), $expect:literal, |$v:ident| $ok:expr) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct $name(pub $t);
        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let $v = <$t>::deserialize(d)?;
                if $ok {
                    Ok($name($v))
                } else {
                    Err(serde::de::Error::custom(format!(
                        concat!("invalid value {:?}: expected ", $expect),
                        $v
                    )))
                }
            }
        }
    };
}

/// A number that must be > 0 (and finite).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Positive<T>(pub T);

impl<'de> Deserialize<'de> for Positive<u32> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = u32::deserialize(d)?;
        if v > 0 {
            Ok(Positive(v))
        } else {
            Err(serde::de::Error::custom(
                "invalid value 0: expected a positive integer",
            ))
        }
    }
}

impl<'de> Deserialize<'de> for Positive<f32> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f32::deserialize(d)?;
        if v > 0.0 && v.is_finite() {
            Ok(Positive(v))
        } else {
            Err(serde::de::Error::custom(format!(
                "invalid value {v}: expected a finite number > 0"
            )))
        }
    }
}

validated!(
    /// A finite number.
    Finite(f32), "a finite number", |v| v.is_finite()
);
validated!(
    /// A finite number ≥ 0.
    NonNegative(f32), "a finite number >= 0", |v| v.is_finite() && v >= 0.0
);
validated!(
    /// A number in [0, 1].
    UnitInterval(f32), "a number in [0, 1]", |v| (0.0..=1.0).contains(&v)
);
validated!(
    /// Three finite numbers.
    Finite3([f32; 3]), "three finite numbers", |v| v.iter().all(|x| x.is_finite())
);
validated!(
    /// Three finite numbers ≥ 0.
    NonNegative3([f32; 3]), "three finite numbers >= 0", |v| v.iter().all(|x| x.is_finite() && *x >= 0.0)
);

/// An albedo: one number or three, each in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Albedo(pub [f32; 3]);

impl<'de> Deserialize<'de> for Albedo {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Grey(f32),
            Rgb([f32; 3]),
        }
        let v = match Raw::deserialize(d)? {
            Raw::Grey(g) => [g; 3],
            Raw::Rgb(c) => c,
        };
        if v.iter().all(|x| (0.0..=1.0).contains(x)) {
            Ok(Albedo(v))
        } else {
            Err(serde::de::Error::custom(format!(
                "invalid value {v:?}: expected a reflectance (one number or three) in [0, 1]"
            )))
        }
    }
}
