//! Shapes: mesh files (OBJ, PLY), generated quads and spheres, key shapes of deforming
//! meshes; splitting off static triangles, cleaning, and orienting windings.

use super::motion::resample;
use super::{rgb, Builder, Part};
use crate::math::Rgb;
use crate::scene::desc::{ShapeDesc, ShapeKind};
use crate::scene::error::SceneError;
use crate::scene::obj::{self, ObjFile};
use crate::scene::shapes::{self, Generated};
use glam::Vec3;
use std::ops::Range;
use std::path::PathBuf;
use toml::Spanned;

impl Builder<'_> {
    pub(super) fn resolve(&self, file: &Spanned<String>) -> Result<PathBuf, SceneError> {
        self.resolve_as(file, "mesh file")
    }

    /// The path of `file` (relative to the scene file), which must be a readable file;
    /// `what` names it in errors.
    pub(super) fn resolve_as(
        &self,
        file: &Spanned<String>,
        what: &str,
    ) -> Result<PathBuf, SceneError> {
        let p = self.dir.join(file.get_ref());
        if p.exists() && !p.is_file() {
            return Err(self.err(
                file.span(),
                format!(
                    "{what} `{}` is not a readable file ({})",
                    file.get_ref(),
                    p.display()
                ),
            ));
        }
        if !p.is_file() {
            return Err(self.err(
                file.span(),
                format!(
                    "{what} `{}` not found (looked for {})",
                    file.get_ref(),
                    p.display()
                ),
            ));
        }
        Ok(p)
    }

    pub(super) fn reject_keys(
        &self,
        s: &ShapeDesc,
        keys: &[(&str, Option<Range<usize>>)],
    ) -> Result<(), SceneError> {
        for (key, span) in keys {
            if let Some(span) = span {
                return Err(self.err(
                    span.clone(),
                    format!(
                        "key `{key}` does not apply to a shape of type `{:?}`",
                        s.kind.get_ref()
                    )
                    .to_lowercase(),
                ));
            }
        }
        Ok(())
    }

    pub(super) fn shape(&mut self, s: &ShapeDesc) -> Result<(), SceneError> {
        if *s.kind.get_ref() == ShapeKind::Instance {
            return self.instance_shape(s);
        }
        let span = |o: &Option<Spanned<_>>| o.as_ref().map(|x: &Spanned<_>| x.span());
        self.reject_keys(
            s,
            &[
                ("prototype", s.prototype.as_ref().map(Spanned::span)),
                (
                    "transforms_file",
                    s.transforms_file.as_ref().map(Spanned::span),
                ),
            ],
        )?;
        let mesh_keys = [
            ("file", s.file.as_ref().map(Spanned::span)),
            ("keys", s.keys.as_ref().map(Spanned::span)),
            ("key_times", s.key_times.as_ref().map(Spanned::span)),
            ("rigid_keys", s.rigid_keys.as_ref().map(Spanned::span)),
            ("normal_maps", s.normal_maps.as_ref().map(Spanned::span)),
        ];
        let quad_keys = [("corners", s.corners.as_ref().map(Spanned::span))];
        let sphere_keys = [
            ("center", s.center.as_ref().map(Spanned::span)),
            ("radius", s.radius.as_ref().map(Spanned::span)),
            ("subdivisions", span(&s.subdivisions)),
        ];
        let material = match &s.material {
            Some(m) => Some(self.named_material(m)?),
            None => None,
        };
        let emission = s
            .emission
            .map(|e| rgb(e.0))
            .filter(|e| e.max_element() > 0.0);
        let parts = match s.kind.get_ref() {
            ShapeKind::Mesh => {
                self.reject_keys(s, &quad_keys)?;
                self.reject_keys(s, &sphere_keys)?;
                self.mesh_parts(s, material, emission)?
            }
            ShapeKind::Quad => {
                self.reject_keys(s, &mesh_keys)?;
                self.reject_keys(s, &sphere_keys)?;
                let Some(c) = &s.corners else {
                    return Err(self.err(s.kind.span(), "a quad needs `corners` (four points)"));
                };
                let g = shapes::quad(c.get_ref().map(|v| Vec3::from(v.0)));
                vec![self.generated_part(s, "quad", g, material, emission)]
            }
            ShapeKind::Sphere => {
                self.reject_keys(s, &mesh_keys)?;
                self.reject_keys(s, &quad_keys)?;
                let (Some(center), Some(radius)) = (&s.center, &s.radius) else {
                    return Err(self.err(s.kind.span(), "a sphere needs `center` and `radius`"));
                };
                let level = match &s.subdivisions {
                    Some(l) if *l.get_ref() > 8 => {
                        return Err(self.err(l.span(), "subdivisions must be 0 to 8"));
                    }
                    Some(l) => *l.get_ref(),
                    None => 4,
                };
                let g =
                    shapes::icosphere(Vec3::from(center.get_ref().0), radius.get_ref().0, level);
                vec![self.generated_part(s, "sphere", g, material, emission)]
            }
            ShapeKind::Instance => unreachable!("instances are placed above"),
        };
        self.place(s, parts)
    }

    fn generated_part(
        &mut self,
        s: &ShapeDesc,
        kind: &str,
        g: Generated,
        material: Option<u32>,
        emission: Option<Rgb>,
    ) -> Part {
        let material = material.unwrap_or_else(|| self.default_material());
        Part {
            name: s.name.clone().unwrap_or_else(|| kind.to_string()),
            keys: vec![g.positions],
            normals: g.normals.map(|n| vec![n]),
            uvs: Some(g.uvs),
            indices: g.indices,
            material,
            emission,
        }
    }

    /// Loads the OBJ file(s) of a mesh shape into parts, one per material group.
    fn mesh_parts(
        &mut self,
        s: &ShapeDesc,
        material: Option<u32>,
        emission: Option<Rgb>,
    ) -> Result<Vec<Part>, SceneError> {
        let files: Vec<&Spanned<String>> = match (&s.file, &s.keys) {
            (Some(f), None) => vec![f],
            (None, Some(k)) if k.get_ref().len() >= 2 => k.get_ref().iter().collect(),
            (None, Some(k)) => {
                return Err(self.err(k.span(), "`keys` needs at least two OBJ files"));
            }
            (Some(f), Some(_)) => {
                return Err(self.err(f.span(), "give either `file` or `keys`, not both"));
            }
            (None, None) => {
                return Err(self.err(
                    s.kind.span(),
                    "a mesh needs `file` (or `keys` for a deforming mesh)",
                ));
            }
        };
        let objs = self.load_key_files(&files)?;
        let first = &objs[0].1;
        let key_times = self.key_times(s, files.len())?;
        let file_label = files[0].get_ref().clone();
        let mut parts = Vec::new();
        for (g, group) in first.groups.iter().enumerate() {
            let mut keys: Vec<Vec<Vec3>> = objs
                .iter()
                .map(|(_, o)| o.groups[g].positions.clone())
                .collect();
            let mut normals: Option<Vec<Vec<Vec3>>> = objs
                .iter()
                .map(|(_, o)| o.groups[g].normals.clone())
                .collect();
            // Texture coordinates do not move: the first key's are used.
            let uvs = group.uvs.clone();
            if let Some(times) = &key_times {
                keys = resample(&keys, times);
                normals = normals.map(|n| resample(&n, times));
            }
            let mtl = group.material.and_then(|i| first.materials.get(i));
            let mat = match (material, mtl) {
                (Some(m), _) => m,
                (None, Some(m)) => {
                    let maps = first.maps.get(&m.name).map_or(&[][..], Vec::as_slice);
                    let convention = s
                        .normal_maps
                        .as_ref()
                        .map_or_else(Default::default, |c| c.get_ref().0);
                    self.mtl_material(&file_label, m, maps, convention)?
                }
                (None, None) => self.default_material(),
            };
            let ke = mtl
                .and_then(|m| m.emissive)
                .map(rgb)
                .filter(|e| e.is_finite() && e.max_element() > 0.0);
            parts.push(Part {
                name: s.name.clone().unwrap_or_else(|| {
                    if group.name.is_empty() {
                        file_label.clone()
                    } else {
                        format!("{file_label}:{}", group.name)
                    }
                }),
                keys,
                normals,
                uvs,
                indices: group.indices.clone(),
                material: mat,
                emission: emission.or(ke.map(|e| e.max(Rgb::ZERO))),
            });
        }
        Ok(parts)
    }

    /// Reads the mesh files of a shape (one, or the key shapes of a deforming mesh) and
    /// checks that every key has the topology of the first.
    fn load_key_files(
        &mut self,
        files: &[&Spanned<String>],
    ) -> Result<Vec<(PathBuf, ObjFile)>, SceneError> {
        let mut objs = Vec::with_capacity(files.len());
        for f in files {
            let path = self.resolve(f)?;
            let is_ply = path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("ply"));
            let o = if is_ply {
                crate::scene::ply::load(&path)?
            } else {
                obj::load(&path)?
            };
            for w in &o.warnings {
                self.warnings.push(format!("{}: {w}", path.display()));
            }
            self.files.push(path.clone());
            self.files.extend(o.mtl_files.iter().cloned());
            objs.push((path, o));
        }
        let first = &objs[0].1;
        // Every key must have the same topology as the first.
        for (k, (path, o)) in objs.iter().enumerate().skip(1) {
            let same = o.groups.len() == first.groups.len()
                && o.groups
                    .iter()
                    .zip(&first.groups)
                    .all(|(a, b)| a.indices == b.indices && a.positions.len() == b.positions.len());
            if !same {
                return Err(self.err(
                    files[k].span(),
                    format!(
                        "key shape {} does not have the topology of {} (same groups, faces and vertex order needed)",
                        path.display(),
                        objs[0].0.display()
                    ),
                ));
            }
        }
        Ok(objs)
    }
}
