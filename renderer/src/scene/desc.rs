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
    /// Light from infinitely far away (a constant colour or a lat-long map).
    #[serde(default)]
    pub environment: Option<Spanned<EnvironmentDesc>>,
    /// Named materials, referenced by shapes (and overriding MTL materials of that name).
    #[serde(default)]
    pub materials: BTreeMap<String, MaterialDesc>,
    /// The shapes.
    #[serde(default)]
    pub shapes: Vec<ShapeDesc>,
    /// A sequence of frames over the scene's time (absent: one still frame).
    #[serde(default)]
    pub animation: Option<AnimationDesc>,
    /// Named groups of shapes placed by `instance` shapes (instancing).
    #[serde(default)]
    pub prototypes: BTreeMap<String, PrototypeDesc>,
}

/// `[animation]`: the scene's normalised time [0, 1] spans `frames` frames; every key
/// (geometry, instance, camera) is given over that sequence time, and each frame's shutter
/// comes from `shutter_angle` (the camera's `shutter` is then not allowed).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnimationDesc {
    /// Frames in the sequence.
    pub frames: Positive<u32>,
    /// Frames per second (default 24): the sequence lasts `frames / fps` seconds.
    pub fps: Option<Positive<f32>>,
    /// How long the shutter is open per frame, in degrees of a frame (default 180:
    /// half a frame, a film camera's rotary shutter), in [0, 360].
    pub shutter_angle: Option<Spanned<f32>>,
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
    /// Sample sequence (default `sobol`).
    pub sampler: Option<crate::sampler::SamplerKind>,
    /// Russian roulette: `"off"`, `"throughput"` (default), or a survival probability.
    pub roulette: Option<RouletteKind>,
    /// Path segments before Russian roulette may end a path (default
    /// [`super::DEFAULT_ROULETTE_DEPTH`]).
    pub roulette_depth: Option<u32>,
    /// Exposure in stops for PNG output (default 0).
    pub exposure: Option<Finite>,
    /// Material texture filtering: `"mip"` (default) or `"bilinear"`.
    pub texture_filter: Option<Named<crate::texture::TextureFilter>>,
    /// How the light to sample is chosen: `"spatial"` (default) or `"power"`.
    pub light_choice: Option<Named<crate::light::LightChoice>>,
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

/// `[environment]`: constant `radiance` from every direction, or a lat-long `map` (one of
/// the two; the map convention is in `light/envmap.rs`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentDesc {
    /// Constant radiance (linear RGB).
    pub radiance: Option<Spanned<ColorDesc>>,
    /// A lat-long `.hdr` or `.exr` image, relative to the scene file.
    pub map: Option<Spanned<String>>,
    /// `map`: rotation about the up axis (+y) in degrees, counter-clockwise seen from
    /// above (default 0).
    pub rotate: Option<Spanned<Finite>>,
    /// `map`: factor on every pixel (default 1).
    pub scale: Option<Spanned<NonNegative>>,
    /// How next-event estimation samples it, `"importance"` (default: a map by its
    /// luminance, a constant radiance by the cosine at the receiver) or `"uniform"`
    /// (over the sphere).
    pub sampling: Option<Spanned<crate::light::EnvSampling>>,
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
/// error points at its key). Every colour and scalar parameter is a value or a texture
/// ([`ParamDesc`]).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialDesc {
    /// The kind.
    #[serde(rename = "type")]
    pub kind: Spanned<MaterialKind>,
    /// `diffuse`, `mirror`: albedo in [0, 1] (defaults 0.5 and 1).
    pub reflectance: Option<Spanned<ParamDesc<Albedo>>>,
    /// `conductor`: Schlick F0 in [0, 1] (default 0.9).
    pub f0: Option<Spanned<ParamDesc<Albedo>>>,
    /// `conductor`, `glossy`: GGX alpha in [0, 1] (default 0.2; 0 is a perfect mirror).
    pub roughness: Option<Spanned<ParamDesc<UnitInterval>>>,
    /// `glossy`: diffuse albedo (default 0.5).
    pub diffuse: Option<Spanned<ParamDesc<Albedo>>>,
    /// `glossy`: specular F0 (default 0.04).
    pub specular: Option<Spanned<ParamDesc<Albedo>>>,
    /// `dielectric`: index of refraction inside over outside (default 1.5).
    pub eta: Option<Spanned<ParamDesc<Positive<f32>>>>,
    /// Every kind: coverage in [0, 1] for cut-outs (default 1, opaque); a texture reads
    /// its alpha channel when it has one.
    pub alpha: Option<Spanned<ParamDesc<UnitInterval>>>,
    /// Every kind: a tangent-space normal map (linear data).
    pub normal_map: Option<Spanned<TextureDesc>>,
    /// Every kind: a height (bump) map; `scale` is the height in scene units of a texel
    /// value of 1.
    pub bump_map: Option<Spanned<TextureDesc>>,
}

/// A parameter: a value, or a texture table `{ texture = "file.png", ... }`.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamDesc<V> {
    /// The same value everywhere.
    Value(V),
    /// An image looked up at the texture coordinates.
    Texture(TextureDesc),
}

impl<'de, V: serde::de::DeserializeOwned> Deserialize<'de> for ParamDesc<V> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        // Through a `toml::Value`, to choose by shape (a table is a texture): an untagged
        // enum would hide both variants' messages behind "did not match any variant".
        let v = toml::Value::deserialize(d)?;
        if v.is_table() {
            TextureDesc::deserialize(v)
                .map(ParamDesc::Texture)
                .map_err(|e| D::Error::custom(format!("texture: {}", e.message())))
        } else {
            V::deserialize(v).map(ParamDesc::Value).map_err(|e| {
                D::Error::custom(format!(
                    "{}, or a texture `{{ texture = \"file.png\" }}`",
                    e.message()
                ))
            })
        }
    }
}

/// A texture reference: `{ texture = "wood.png", channel = "r", srgb = true, scale = 1,
/// wrap = "repeat" }`; the path is relative to the scene file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextureDesc {
    /// The image file (PNG, JPEG, TGA, BMP, HDR, EXR).
    pub texture: String,
    /// The channel a scalar parameter reads: `r`, `g`, `b` or `a` (default `r`; for
    /// `alpha`, `a` when the image has an alpha channel).
    pub channel: Option<Named<crate::texture::Channel>>,
    /// Whether 8- and 16-bit colour channels are sRGB-encoded (default: true for colour
    /// parameters, false for scalars and normal maps).
    pub srgb: Option<bool>,
    /// Multiplies the value (default 1).
    pub scale: Option<NonNegative>,
    /// `repeat` (default) or `clamp`.
    pub wrap: Option<Named<crate::texture::Wrap>>,
    /// For `normal_map` only: which way green points, `opengl` (+v, default) or
    /// `directx` (−v).
    pub convention: Option<Named<crate::material::TangentConvention>>,
}

/// A value given by its name (an enum with `FromStr`, e.g. a wrap mode).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Named<T>(pub T);

impl<'de, T: std::str::FromStr<Err = String>> Deserialize<'de> for Named<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map(Named).map_err(serde::de::Error::custom)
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
    /// `mesh`, deformation: trace a part whose key shapes differ only by a translation
    /// (to float rounding) as a rigidly moving instance of its first key, not as a
    /// deforming mesh (default true; false keeps every part deforming).
    pub rigid_keys: Option<Spanned<bool>>,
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
    /// Meshes: the convention of the MTL's `norm` normal maps, `opengl` (green towards
    /// +v, default) or `directx` (−v).
    pub normal_maps: Option<Spanned<Named<crate::material::TangentConvention>>>,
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
