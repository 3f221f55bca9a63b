//! Instancing: prototypes (named groups of shapes, built once in object space when first
//! instanced) and the `instance` shapes that place them, one by `transform` or `motion`,
//! or many by a transforms file ([`super::transforms`]).
//!
//! Prototypes do not nest: a prototype's shapes cannot be instances, which also rules out
//! cycles of prototypes. They hold no emitters (each instance would be a separate area
//! light, which the light list does not model) and no rigid motion (the instances move).

use super::{transforms, Builder, MAX_TIME_STEPS};
use crate::accel::Prototype;
use crate::motion::{Instance, Trs};
use crate::scene::desc::ShapeDesc;
use crate::scene::error::SceneError;
use toml::Spanned;

impl Builder<'_> {
    /// Adds the instances of an `instance` shape (building its prototype if needed).
    pub(super) fn instance_shape(&mut self, s: &ShapeDesc) -> Result<(), SceneError> {
        self.reject_keys(
            s,
            &[
                ("file", s.file.as_ref().map(Spanned::span)),
                ("keys", s.keys.as_ref().map(Spanned::span)),
                ("key_times", s.key_times.as_ref().map(Spanned::span)),
                ("rigid_keys", s.rigid_keys.as_ref().map(Spanned::span)),
                ("corners", s.corners.as_ref().map(Spanned::span)),
                ("center", s.center.as_ref().map(Spanned::span)),
                ("radius", s.radius.as_ref().map(Spanned::span)),
                ("subdivisions", s.subdivisions.as_ref().map(Spanned::span)),
                ("material", s.material.as_ref().map(Spanned::span)),
                ("time_range", s.time_range.as_ref().map(Spanned::span)),
            ],
        )?;
        if s.emission.is_some() || s.two_sided || s.flip_normals {
            return Err(self.err(
                s.kind.span(),
                "an instance takes no `emission`, `two_sided` or `flip_normals` (its prototype's shapes do)",
            ));
        }
        let Some(name) = &s.prototype else {
            return Err(self.err(
                s.kind.span(),
                "an instance needs `prototype` (the name of a [prototypes.NAME] table)",
            ));
        };
        if let Some(outer) = &self.in_prototype {
            return Err(self.err(
                s.kind.span(),
                format!(
                    "prototype `{outer}` contains an instance of `{}`: prototypes cannot contain instances (nested instancing is not supported, so neither are cycles of prototypes)",
                    name.get_ref()
                ),
            ));
        }
        let prototype = self.prototype(name)?;
        let placements = match &s.transforms_file {
            Some(f) => {
                if s.transform.is_some() || s.motion.is_some() {
                    return Err(self.err(
                        f.span(),
                        "give either `transforms_file` or `transform`/`motion`, not both",
                    ));
                }
                let path = self.resolve_as(f, "transforms file")?;
                let text = std::fs::read_to_string(&path).map_err(|source| SceneError::Io {
                    path: path.clone(),
                    source,
                })?;
                transforms::parse(&path, &text, MAX_TIME_STEPS)?
            }
            None => {
                let fixed = match &s.transform {
                    Some(t) => Some(self.trs(t)?),
                    None => None,
                };
                let motion = self.motion_keys(s, fixed.is_some())?;
                vec![motion.unwrap_or_else(|| vec![fixed.unwrap_or(Trs::IDENTITY)])]
            }
        };
        self.features.insert("instancing".into());
        for mut keys in placements {
            if keys.windows(2).any(|w| w[0] != w[1]) {
                self.features.insert("rigid motion blur".into());
            } else {
                // Equal keys are a fixed placement.
                keys.truncate(1);
            }
            self.geometry.instances.push(Instance { prototype, keys });
        }
        Ok(())
    }

    /// The index of prototype `name`, built on its first use.
    fn prototype(&mut self, name: &Spanned<String>) -> Result<u32, SceneError> {
        if let Some(&p) = self.prototype_ids.get(name.get_ref()) {
            return Ok(p);
        }
        let descs = self.prototype_descs;
        let Some(desc) = descs.get(name.get_ref()) else {
            let known: Vec<&str> = descs.keys().map(String::as_str).collect();
            return Err(self.err(
                name.span(),
                format!(
                    "unknown prototype `{}` ({})",
                    name.get_ref(),
                    if known.is_empty() {
                        "the scene defines no [prototypes]".to_string()
                    } else {
                        format!("defined: {}", known.join(", "))
                    }
                ),
            ));
        };
        let first = self.geometry.meshes.len() as u32;
        self.in_prototype = Some(name.get_ref().clone());
        let built = desc.shapes.iter().try_for_each(|shape| self.shape(shape));
        self.in_prototype = None;
        built?;
        let meshes: Vec<u32> = (first..self.geometry.meshes.len() as u32).collect();
        if meshes.is_empty() {
            self.warnings.push(format!(
                "prototype `{}` has no triangles: its instances show nothing",
                name.get_ref()
            ));
        }
        self.geometry.prototypes.push(Prototype { meshes });
        let id = self.geometry.prototypes.len() as u32 - 1;
        self.prototype_ids.insert(name.get_ref().clone(), id);
        Ok(id)
    }
}
