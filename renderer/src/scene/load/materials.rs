//! Materials: `[materials.NAME]` tables and the MTL mapping (README's table), with their
//! textures (decoded once each through the builder's [`crate::texture::TextureCache`]).

use super::{rgb, Builder};
use crate::bsdf::roughness_from_phong_exponent;
use crate::material::{
    ConductorMaterial, DielectricMaterial, DiffuseMaterial, GlossyMaterial, Material,
    MirrorMaterial, NormalMap, Param, SurfaceMaps, TangentConvention,
};
use crate::math::Rgb;
use crate::scene::desc::{
    Albedo, MaterialDesc, MaterialKind, ParamDesc, TextureDesc, UnitInterval,
};
use crate::scene::error::SceneError;
use crate::scene::obj::{MtlMap, MtlMapKind};
use crate::texture::{Channel, TextureParam, Wrap};
use std::ops::Range;
use toml::Spanned;

/// How a texture is read: as colour (sRGB by default, r g b) or as data (linear, one
/// channel), and the largest value it may give.
#[derive(Clone, Copy)]
struct Use {
    colour: bool,
    /// Alpha reads the image's alpha channel by default, when it has one.
    alpha: bool,
    max: f32,
    /// A tangent-space normal map (it takes `convention`).
    normal: bool,
}

const COLOUR: Use = Use {
    colour: true,
    alpha: false,
    max: 1.0,
    normal: false,
};
const UNIT: Use = Use {
    colour: false,
    alpha: false,
    max: 1.0,
    normal: false,
};
const ALPHA: Use = Use {
    colour: false,
    alpha: true,
    max: 1.0,
    normal: false,
};
const DATA: Use = Use {
    colour: false,
    alpha: false,
    max: f32::INFINITY,
    normal: false,
};
const NORMAL: Use = Use {
    normal: true,
    ..DATA
};

impl Builder<'_> {
    pub(super) fn add_material(
        &mut self,
        name: String,
        material: Material,
        maps: SurfaceMaps,
    ) -> u32 {
        let id = self.materials.len() as u32;
        self.materials.push(material);
        self.surface_maps.push(maps);
        self.by_name.insert(name.clone(), id);
        self.material_names.push(name);
        id
    }

    /// A texture table of the scene file (at `span`) → texture parameter.
    fn toml_texture(
        &mut self,
        span: Range<usize>,
        t: &TextureDesc,
        using: Use,
    ) -> Result<TextureParam, SceneError> {
        if t.convention.is_some() && !using.normal {
            return Err(self.err(
                span,
                "`convention` applies to `normal_map` only (which way its green channel points)",
            ));
        }
        if using.colour && t.channel.is_some() {
            return Err(self.err(
                span,
                "`channel` applies to scalar parameters; a colour reads r, g and b",
            ));
        }
        let path = self.dir.join(&t.texture);
        let srgb = t.srgb.unwrap_or(using.colour);
        let texture = self
            .textures
            .load(&path, srgb)
            .map_err(|e| self.err(span.clone(), e))?;
        let channel = match &t.channel {
            Some(c) => c.0,
            None if using.alpha && texture.has_alpha() => Channel::A,
            None => Channel::R,
        };
        Ok(TextureParam {
            texture,
            channel,
            scale: t.scale.map_or(1.0, |s| s.0),
            wrap: t.wrap.map_or(Wrap::Repeat, |w| w.0),
            srgb,
            max: using.max,
        })
    }

    /// A colour key: its value, its texture, or `default` (grey).
    fn colour(
        &mut self,
        v: &Option<Spanned<ParamDesc<Albedo>>>,
        default: f32,
    ) -> Result<Param<Rgb>, SceneError> {
        Ok(match v {
            None => Param::Constant(Rgb::splat(default)),
            Some(s) => match s.get_ref() {
                ParamDesc::Value(a) => Param::Constant(Rgb::from(a.0)),
                ParamDesc::Texture(t) => Param::Texture(self.toml_texture(s.span(), t, COLOUR)?),
            },
        })
    }

    /// A scalar key: its value (through `value`), its texture, or `default`.
    fn scalar<V>(
        &mut self,
        v: &Option<Spanned<ParamDesc<V>>>,
        default: f32,
        value: impl Fn(&V) -> f32,
        using: Use,
    ) -> Result<Param<f32>, SceneError> {
        Ok(match v {
            None => Param::Constant(default),
            Some(s) => match s.get_ref() {
                ParamDesc::Value(x) => Param::Constant(value(x)),
                ParamDesc::Texture(t) => Param::Texture(self.toml_texture(s.span(), t, using)?),
            },
        })
    }

    /// A `[materials.NAME]` table → material and surface maps, rejecting keys of other
    /// kinds.
    pub(super) fn material(
        &mut self,
        name: &str,
        m: &MaterialDesc,
    ) -> Result<(Material, SurfaceMaps), SceneError> {
        let kind = *m.kind.get_ref();
        // The material table: each kind's keys, then (below) its parameters and defaults.
        let takes = match kind {
            MaterialKind::Diffuse => DiffuseMaterial::KEYS,
            MaterialKind::Mirror => MirrorMaterial::KEYS,
            MaterialKind::Conductor => ConductorMaterial::KEYS,
            MaterialKind::Glossy => GlossyMaterial::KEYS,
            MaterialKind::Dielectric => DielectricMaterial::KEYS,
        };
        let present: [(&str, Option<Range<usize>>); 6] = [
            ("reflectance", m.reflectance.as_ref().map(Spanned::span)),
            ("f0", m.f0.as_ref().map(Spanned::span)),
            ("roughness", m.roughness.as_ref().map(Spanned::span)),
            ("diffuse", m.diffuse.as_ref().map(Spanned::span)),
            ("specular", m.specular.as_ref().map(Spanned::span)),
            ("eta", m.eta.as_ref().map(Spanned::span)),
        ];
        for (key, span) in present {
            if let (Some(span), false) = (span, takes.contains(&key)) {
                return Err(self.err(
                    span,
                    format!(
                        "material `{name}`: key `{key}` does not apply to type `{kind:?}` (it takes: {}, and alpha, normal_map, bump_map)",
                        takes.join(", ")
                    )
                    .to_lowercase(),
                ));
            }
        }
        let rough = |r: &UnitInterval| r.0;
        let material = match kind {
            MaterialKind::Diffuse => Material::Diffuse(DiffuseMaterial {
                reflectance: self.colour(&m.reflectance, 0.5)?,
            }),
            MaterialKind::Mirror => Material::Mirror(MirrorMaterial {
                reflectance: self.colour(&m.reflectance, 1.0)?,
            }),
            MaterialKind::Conductor => Material::Conductor(ConductorMaterial {
                f0: self.colour(&m.f0, 0.9)?,
                alpha: self.scalar(&m.roughness, 0.2, rough, UNIT)?,
            }),
            MaterialKind::Glossy => Material::Glossy(GlossyMaterial {
                diffuse: self.colour(&m.diffuse, 0.5)?,
                specular: self.colour(&m.specular, 0.04)?,
                alpha: self.scalar(&m.roughness, 0.2, rough, UNIT)?,
            }),
            MaterialKind::Dielectric => Material::Dielectric(DielectricMaterial {
                eta: self.scalar(&m.eta, 1.5, |e| e.0, DATA)?,
            }),
        };
        let alpha = match &m.alpha {
            // A constant 1 is opaque: no cut-out to test.
            Some(_) => Some(self.scalar(&m.alpha, 1.0, rough, ALPHA)?)
                .filter(|a| a.constant() != Some(1.0)),
            None => None,
        };
        let normal = match (&m.normal_map, &m.bump_map) {
            (Some(_), Some(b)) => {
                return Err(self.err(
                    b.span(),
                    format!("material `{name}`: give `normal_map` or `bump_map`, not both"),
                ));
            }
            (Some(n), None) => Some(NormalMap::Tangent(
                self.toml_texture(n.span(), n.get_ref(), NORMAL)?,
                n.get_ref()
                    .convention
                    .map_or_else(Default::default, |c| c.0),
            )),
            (None, Some(b)) => Some(NormalMap::Bump(self.toml_texture(
                b.span(),
                b.get_ref(),
                DATA,
            )?)),
            (None, None) => None,
        };
        Ok((material, SurfaceMaps { alpha, normal }))
    }

    /// An MTL texture statement → texture parameter. A missing or unreadable image is an
    /// error for `map_d` (a silently opaque leaf changes the image's structure) and a
    /// warning otherwise (the constant is used).
    fn mtl_texture(
        &mut self,
        material: &str,
        map: &MtlMap,
        using: Use,
    ) -> Result<Option<TextureParam>, SceneError> {
        let dir = map
            .mtl
            .parent()
            .map(std::path::Path::to_path_buf)
            .unwrap_or_default();
        let texture = match self.textures.load(&dir.join(&map.file), using.colour) {
            Ok(t) => t,
            Err(e) if map.kind == MtlMapKind::Alpha => {
                return Err(SceneError::at_line(
                    &map.mtl,
                    map.line,
                    map.col,
                    format!(
                        "material `{material}`: alpha map ({}): {e} (an alpha map is required: a leaf drawn opaque changes the image)",
                        map.keyword
                    ),
                ));
            }
            Err(e) => {
                self.warnings.push(format!(
                    "{}:{}:{}: material `{material}`: {}: {e}; ignoring the map",
                    map.mtl.display(),
                    map.line,
                    map.col,
                    map.keyword
                ));
                return Ok(None);
            }
        };
        let channel = match map.channel {
            Some(c) => c,
            None if using.alpha && texture.has_alpha() => Channel::A,
            None => Channel::R,
        };
        Ok(Some(TextureParam {
            texture,
            channel,
            scale: if map.kind == MtlMapKind::Bump {
                map.bump_scale.unwrap_or(1.0)
            } else {
                1.0
            },
            wrap: if map.clamp { Wrap::Clamp } else { Wrap::Repeat },
            srgb: using.colour,
            max: using.max,
        }))
    }

    /// An MTL material → material (see the README's mapping table), or the scene's
    /// material of the same name, which overrides it.
    /// `convention`: that of its `norm` map (the shape's `normal_maps`).
    pub(super) fn mtl_material(
        &mut self,
        file: &str,
        m: &tobj::Material,
        maps: &[MtlMap],
        convention: TangentConvention,
    ) -> Result<u32, SceneError> {
        if let Some(&id) = self.by_name.get(&m.name) {
            return Ok(id);
        }
        // The same MTL material read with another normal-map convention is another material.
        let key = match convention {
            TangentConvention::OpenGl => format!("{file}:{}", m.name),
            c => format!("{file}:{} ({} normal map)", m.name, c.name()),
        };
        if let Some(&id) = self.by_name.get(&key) {
            return Ok(id);
        }
        // The last statement of each kind wins, as in most MTL readers.
        let (mut kd_t, mut ks_t, mut rough_t, mut alpha_t, mut bump_t, mut norm_t) =
            (None, None, None, None, None, None);
        for map in maps {
            let (slot, using) = match map.kind {
                MtlMapKind::Diffuse => (&mut kd_t, COLOUR),
                MtlMapKind::Specular => (&mut ks_t, COLOUR),
                MtlMapKind::Roughness => (&mut rough_t, UNIT),
                MtlMapKind::Alpha => (&mut alpha_t, ALPHA),
                MtlMapKind::Bump => (&mut bump_t, DATA),
                MtlMapKind::Normal => (&mut norm_t, DATA),
            };
            let t = self.mtl_texture(&m.name, map, using)?;
            *slot = t.or(slot.take());
        }
        let clamp01 = |c: Option<[f32; 3]>, d: f32| {
            let c = rgb(c.unwrap_or([d; 3]));
            let finite = if c.is_finite() { c } else { Rgb::splat(d) };
            finite.clamp(Rgb::ZERO, Rgb::ONE)
        };
        let kd = clamp01(m.diffuse, 0.5);
        let ks = clamp01(m.specular, 0.0);
        let ns = m.shininess.filter(|s| s.is_finite()).unwrap_or(10.0);
        // A texture replaces its constant (Kd is not multiplied in, as most renderers do).
        let has_kd = kd.max_element() > 0.0 || kd_t.is_some();
        let has_ks = ks.max_element() > 0.0 || ks_t.is_some();
        let kd_p = kd_t.map_or(Param::Constant(kd), Param::Texture);
        let ks_p = ks_t.map_or(Param::Constant(ks), Param::Texture);
        let material = match m.illumination_model.unwrap_or(2) {
            3 | 5 => Material::Mirror(MirrorMaterial {
                reflectance: if has_ks { ks_p } else { kd_p },
            }),
            4 | 6 | 7 => Material::Dielectric(DielectricMaterial {
                eta: Param::Constant(
                    m.optical_density
                        .filter(|n| *n > 0.0 && n.is_finite())
                        .unwrap_or(1.5),
                ),
            }),
            _ if has_ks => {
                let alpha = rough_t.map_or(
                    Param::Constant(roughness_from_phong_exponent(ns)),
                    Param::Texture,
                );
                if has_kd {
                    Material::Glossy(GlossyMaterial {
                        diffuse: kd_p,
                        specular: ks_p,
                        alpha,
                    })
                } else {
                    Material::Conductor(ConductorMaterial { f0: ks_p, alpha })
                }
            }
            _ => Material::Diffuse(DiffuseMaterial { reflectance: kd_p }),
        };
        // A normal map is preferred to a bump map when both are given (Sponza's MTL has
        // both: the height maps were derived from the normal maps).
        let normal = match (norm_t, bump_t) {
            (Some(n), _) => Some(NormalMap::Tangent(n, convention)),
            (None, Some(b)) => Some(NormalMap::Bump(b)),
            (None, None) => None,
        };
        let maps = SurfaceMaps {
            alpha: alpha_t.map(Param::Texture),
            normal,
        };
        Ok(self.add_material(key, material, maps))
    }

    pub(super) fn named_material(&self, m: &Spanned<String>) -> Result<u32, SceneError> {
        self.by_name.get(m.get_ref()).copied().ok_or_else(|| {
            let mut known: Vec<&str> = self
                .material_names
                .iter()
                .filter(|n| !n.contains(':'))
                .map(String::as_str)
                .collect();
            known.sort_unstable();
            self.err(
                m.span(),
                format!(
                    "unknown material `{}` (defined: {})",
                    m.get_ref(),
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                ),
            )
        })
    }

    pub(super) fn default_material(&mut self) -> u32 {
        match self.by_name.get("<default>") {
            Some(&id) => id,
            None => self.add_material(
                "<default>".into(),
                Material::Diffuse(DiffuseMaterial {
                    reflectance: Param::Constant(Rgb::splat(0.5)),
                }),
                SurfaceMaps::default(),
            ),
        }
    }
}
