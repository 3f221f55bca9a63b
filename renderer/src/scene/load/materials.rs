//! Materials: `[materials.NAME]` tables and the MTL mapping (README's table).

use super::{rgb, Builder};
use crate::bsdf::roughness_from_phong_exponent;
use crate::material::{
    ConductorMaterial, DielectricMaterial, DiffuseMaterial, GlossyMaterial, Material,
    MirrorMaterial, Param,
};
use crate::math::Rgb;
use crate::scene::desc::{MaterialDesc, MaterialKind};
use crate::scene::error::SceneError;
use std::ops::Range;
use toml::Spanned;

impl Builder<'_> {
    pub(super) fn add_material(&mut self, name: String, material: Material) -> u32 {
        let id = self.materials.len() as u32;
        self.materials.push(material);
        self.by_name.insert(name.clone(), id);
        self.material_names.push(name);
        id
    }

    /// A `[materials.NAME]` table → material, rejecting keys of other kinds.
    pub(super) fn material(
        &mut self,
        name: &str,
        m: &MaterialDesc,
    ) -> Result<Material, SceneError> {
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
                        "material `{name}`: key `{key}` does not apply to type `{kind:?}` (it takes: {})",
                        takes.join(", ")
                    )
                    .to_lowercase(),
                ));
            }
        }
        let c = Param::Constant;
        Ok(match kind {
            MaterialKind::Diffuse => Material::Diffuse(DiffuseMaterial {
                reflectance: c(m.albedo(&m.reflectance, 0.5)),
            }),
            MaterialKind::Mirror => Material::Mirror(MirrorMaterial {
                reflectance: c(m.albedo(&m.reflectance, 1.0)),
            }),
            MaterialKind::Conductor => Material::Conductor(ConductorMaterial {
                f0: c(m.albedo(&m.f0, 0.9)),
                alpha: Param::Constant(m.roughness_or(0.2)),
            }),
            MaterialKind::Glossy => Material::Glossy(GlossyMaterial {
                diffuse: c(m.albedo(&m.diffuse, 0.5)),
                specular: c(m.albedo(&m.specular, 0.04)),
                alpha: Param::Constant(m.roughness_or(0.2)),
            }),
            MaterialKind::Dielectric => Material::Dielectric(DielectricMaterial {
                eta: Param::Constant(m.eta.as_ref().map_or(1.5, |e| e.get_ref().0)),
            }),
        })
    }

    /// An MTL material → material (see the README's mapping table), or the scene's
    /// material of the same name, which overrides it.
    pub(super) fn mtl_material(&mut self, file: &str, m: &tobj::Material) -> u32 {
        if let Some(&id) = self.by_name.get(&m.name) {
            return id;
        }
        let key = format!("{file}:{}", m.name);
        if let Some(&id) = self.by_name.get(&key) {
            return id;
        }
        let clamp01 = |c: Option<[f32; 3]>, d: f32| {
            let c = rgb(c.unwrap_or([d; 3]));
            let finite = if c.is_finite() { c } else { Rgb::splat(d) };
            finite.clamp(Rgb::ZERO, Rgb::ONE)
        };
        let kd = clamp01(m.diffuse, 0.5);
        let ks = clamp01(m.specular, 0.0);
        let ns = m.shininess.filter(|s| s.is_finite()).unwrap_or(10.0);
        let material = match m.illumination_model.unwrap_or(2) {
            3 | 5 => Material::Mirror(MirrorMaterial {
                reflectance: Param::Constant(if ks.max_element() > 0.0 { ks } else { kd }),
            }),
            4 | 6 | 7 => Material::Dielectric(DielectricMaterial {
                eta: Param::Constant(
                    m.optical_density
                        .filter(|n| *n > 0.0 && n.is_finite())
                        .unwrap_or(1.5),
                ),
            }),
            _ if ks.max_element() > 0.0 => {
                let alpha = Param::Constant(roughness_from_phong_exponent(ns));
                if kd.max_element() > 0.0 {
                    Material::Glossy(GlossyMaterial {
                        diffuse: Param::Constant(kd),
                        specular: Param::Constant(ks),
                        alpha,
                    })
                } else {
                    Material::Conductor(ConductorMaterial {
                        f0: Param::Constant(ks),
                        alpha,
                    })
                }
            }
            _ => Material::Diffuse(DiffuseMaterial {
                reflectance: Param::Constant(kd),
            }),
        };
        self.add_material(key, material)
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
            ),
        }
    }
}
