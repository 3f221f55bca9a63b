//! Scene loading: TOML description → validated, built [`Scene`].
//!
//! Parsing and building are separate: [`desc`](super::desc) is pure data; this module
//! resolves names and files (relative to the scene file), converts MTL materials, bakes
//! fixed transforms, maps motion onto equally spaced time steps, splits static parts off
//! deforming meshes, and builds the light distribution. Every error names the scene file
//! (or mesh file) and the line and column of the offending value.

use super::desc::{
    self, CameraDesc, MaterialDesc, MaterialKind, SceneDesc, ShapeDesc, ShapeKind, TransformDesc,
    FORMAT_VERSION,
};
use super::error::SceneError;
use super::obj;
use super::shapes::{self, Generated};
use super::{MeshShading, RenderSettings, Scene, SceneInfo};
use crate::accel::{Instance, SceneGeometry, Trs};
use crate::bsdf::{
    roughness_from_phong_exponent, Bsdf, Diffuse, Glossy, RoughConductor, SmoothDielectric,
};
use crate::camera::{Camera, LookAt};
use crate::geometry::TriangleMesh;
use crate::light::{environment_power, LightTriangle, Lights, TriangleShape};
use crate::math::{luminance, Rgb};
use glam::{Quat, Vec3};
use std::collections::{BTreeSet, HashMap};
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The built-in default scene (the Cornell box as quads), embedded in the binary so that
/// `ember render` works anywhere.
pub const BUILTIN_CORNELL_BOX: &str = include_str!("../../../scenes/cornell-box.toml");

/// The largest image side accepted (the film alone would need 48 bytes per pixel).
pub const MAX_RESOLUTION: u32 = 32768;

/// Embree's limit on time steps per geometry.
const MAX_TIME_STEPS: usize = 129;

/// The built-in Cornell box.
pub fn builtin_cornell_box() -> Result<Scene, SceneError> {
    load_scene_str(
        BUILTIN_CORNELL_BOX,
        Path::new("<built-in>/cornell-box.toml"),
    )
}

/// Loads a scene file.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    load_scene_str(&text, path)
}

/// Loads a scene from `text`, as if read from `path` (for errors and relative files).
pub fn load_scene_str(text: &str, path: &Path) -> Result<Scene, SceneError> {
    let desc: SceneDesc = toml::from_str(text).map_err(|e| {
        SceneError::at(
            path,
            text,
            e.span().map(|s| s.start),
            e.message().trim_end(),
        )
    })?;
    let b = Builder {
        path,
        text,
        dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        materials: Vec::new(),
        material_names: Vec::new(),
        by_name: HashMap::new(),
        meshes: Vec::new(),
        shading: Vec::new(),
        instances: Vec::new(),
        warnings: Vec::new(),
        features: BTreeSet::new(),
    };
    b.build(desc)
}

struct Builder<'a> {
    path: &'a Path,
    text: &'a str,
    dir: PathBuf,
    materials: Vec<Bsdf>,
    material_names: Vec<String>,
    by_name: HashMap<String, u32>,
    meshes: Vec<TriangleMesh>,
    shading: Vec<MeshShading>,
    instances: Vec<Instance>,
    warnings: Vec<String>,
    features: BTreeSet<String>,
}

/// Geometry of one part of a shape before placement.
struct Part {
    name: String,
    keys: Vec<Vec<Vec3>>,
    normals: Option<Vec<Vec<Vec3>>>,
    indices: Vec<[u32; 3]>,
    material: u32,
    emission: Option<Rgb>,
}

fn rgb(c: [f32; 3]) -> Rgb {
    Rgb::from(c)
}

impl Builder<'_> {
    fn err(&self, span: Range<usize>, msg: impl std::fmt::Display) -> SceneError {
        SceneError::at(self.path, self.text, Some(span.start), msg)
    }

    fn build(mut self, desc: SceneDesc) -> Result<Scene, SceneError> {
        if *desc.version.get_ref() != FORMAT_VERSION {
            return Err(self.err(
                desc.version.span(),
                format!(
                    "unsupported format version {} (this Ember reads version {FORMAT_VERSION})",
                    desc.version.get_ref()
                ),
            ));
        }
        for (name, m) in &desc.materials {
            let bsdf = self.material(name, m)?;
            self.add_material(name.clone(), bsdf);
        }
        for shape in &desc.shapes {
            self.shape(shape)?;
        }
        if let Some(r) = &desc.render.resolution {
            let [w, h] = *r.get_ref();
            if w.0 > MAX_RESOLUTION || h.0 > MAX_RESOLUTION {
                return Err(self.err(
                    r.span(),
                    format!(
                        "resolution {}x{}: each side must be at most {MAX_RESOLUTION}",
                        w.0, h.0
                    ),
                ));
            }
        }
        let settings = settings(&desc.render);
        let camera = self.camera(&desc.camera, &settings)?;
        if camera.is_moving() {
            self.features.insert("camera motion".into());
        }
        let geometry = SceneGeometry {
            meshes: self.meshes,
            instances: self.instances,
        };
        let mut shading = self.shading;
        let environment = desc.environment.as_ref().map(|e| rgb(e.radiance.0));
        let lights = build_lights(&geometry, &mut shading, environment);
        if lights.is_empty() {
            self.warnings.push(
                "the scene has no lights (no emitters and a black or absent environment): the image will be black".into(),
            );
        }
        if geometry.triangle_count() == 0 {
            self.warnings.push("the scene has no triangles".into());
        }
        let info = SceneInfo {
            material_names: self.material_names,
            warnings: self.warnings,
            features: self.features.into_iter().collect(),
        };
        let mut scene = Scene {
            geometry,
            shading,
            materials: self.materials,
            lights,
            camera,
            settings: settings.clone(),
            info,
        };
        scene.set_resolution(settings.width, settings.height);
        Ok(scene)
    }

    fn add_material(&mut self, name: String, bsdf: Bsdf) -> u32 {
        let id = self.materials.len() as u32;
        self.materials.push(bsdf);
        self.by_name.insert(name.clone(), id);
        self.material_names.push(name);
        id
    }

    /// A `[materials.NAME]` table → BSDF, rejecting keys of other kinds.
    fn material(&mut self, name: &str, m: &MaterialDesc) -> Result<Bsdf, SceneError> {
        let kind = *m.kind.get_ref();
        let takes: &[&str] = match kind {
            MaterialKind::Diffuse | MaterialKind::Mirror => &["reflectance"],
            MaterialKind::Conductor => &["f0", "roughness"],
            MaterialKind::Glossy => &["diffuse", "specular", "roughness"],
            MaterialKind::Dielectric => &["eta"],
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
        let albedo = |v: &Option<Spanned<desc::Albedo>>, d: f32| {
            v.as_ref().map_or(Rgb::splat(d), |a| rgb(a.get_ref().0))
        };
        let alpha = m.roughness.as_ref().map_or(0.2, |r| r.get_ref().0);
        Ok(match kind {
            MaterialKind::Diffuse => Bsdf::Diffuse(Diffuse {
                reflectance: albedo(&m.reflectance, 0.5),
            }),
            MaterialKind::Mirror => Bsdf::Mirror(albedo(&m.reflectance, 1.0)),
            MaterialKind::Conductor => conductor(albedo(&m.f0, 0.9), alpha),
            MaterialKind::Glossy => {
                glossy(albedo(&m.diffuse, 0.5), albedo(&m.specular, 0.04), alpha)
            }
            MaterialKind::Dielectric => Bsdf::Dielectric(SmoothDielectric {
                eta: m.eta.as_ref().map_or(1.5, |e| e.get_ref().0),
            }),
        })
    }

    /// An MTL material → BSDF (see the README's mapping table), or the scene's material of
    /// the same name, which overrides it.
    fn mtl_material(&mut self, file: &str, m: &tobj::Material) -> u32 {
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
        let bsdf = match m.illumination_model.unwrap_or(2) {
            3 | 5 => Bsdf::Mirror(if ks.max_element() > 0.0 { ks } else { kd }),
            4 | 6 | 7 => Bsdf::Dielectric(SmoothDielectric {
                eta: m
                    .optical_density
                    .filter(|n| *n > 0.0 && n.is_finite())
                    .unwrap_or(1.5),
            }),
            _ if ks.max_element() > 0.0 => {
                let alpha = roughness_from_phong_exponent(ns);
                if kd.max_element() > 0.0 {
                    glossy(kd, ks, alpha)
                } else {
                    conductor(ks, alpha)
                }
            }
            _ => Bsdf::Diffuse(Diffuse { reflectance: kd }),
        };
        self.add_material(key, bsdf)
    }

    fn resolve(&self, file: &Spanned<String>) -> Result<PathBuf, SceneError> {
        let p = self.dir.join(file.get_ref());
        if p.exists() && !p.is_file() {
            return Err(self.err(
                file.span(),
                format!(
                    "mesh file `{}` is not a readable file ({})",
                    file.get_ref(),
                    p.display()
                ),
            ));
        }
        if !p.is_file() {
            return Err(self.err(
                file.span(),
                format!(
                    "mesh file `{}` not found (looked for {})",
                    file.get_ref(),
                    p.display()
                ),
            ));
        }
        Ok(p)
    }

    fn named_material(&self, m: &Spanned<String>) -> Result<u32, SceneError> {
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

    fn default_material(&mut self) -> u32 {
        match self.by_name.get("<default>") {
            Some(&id) => id,
            None => self.add_material(
                "<default>".into(),
                Bsdf::Diffuse(Diffuse {
                    reflectance: Rgb::splat(0.5),
                }),
            ),
        }
    }

    fn reject_keys(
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

    fn shape(&mut self, s: &ShapeDesc) -> Result<(), SceneError> {
        let span = |o: &Option<Spanned<_>>| o.as_ref().map(|x: &Spanned<_>| x.span());
        let mesh_keys = [
            ("file", s.file.as_ref().map(Spanned::span)),
            ("keys", s.keys.as_ref().map(Spanned::span)),
            ("key_times", s.key_times.as_ref().map(Spanned::span)),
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
        let mut objs = Vec::with_capacity(files.len());
        for f in &files {
            let path = self.resolve(f)?;
            let is_ply = path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("ply"));
            let o = if is_ply {
                super::ply::load(&path)?
            } else {
                obj::load(&path)?
            };
            for w in &o.warnings {
                self.warnings.push(format!("{}: {w}", path.display()));
            }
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
            if let Some(times) = &key_times {
                keys = resample(&keys, times);
                normals = normals.map(|n| resample(&n, times));
            }
            let mtl = group.material.and_then(|i| first.materials.get(i));
            let mat = match (material, mtl) {
                (Some(m), _) => m,
                (None, Some(m)) => self.mtl_material(&file_label, m),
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
                indices: group.indices.clone(),
                material: mat,
                emission: emission.or(ke.map(|e| e.max(Rgb::ZERO))),
            });
        }
        Ok(parts)
    }

    /// Validated key times, or None when keys are equally spaced over [0, 1] already.
    fn key_times(&mut self, s: &ShapeDesc, n: usize) -> Result<Option<Vec<f32>>, SceneError> {
        let Some(t) = &s.key_times else {
            return Ok(None);
        };
        let times = t.get_ref();
        if times.len() != n {
            return Err(self.err(
                t.span(),
                format!("{} key times for {n} key shapes", times.len()),
            ));
        }
        if times.windows(2).any(|w| !(w[1] > w[0]))
            || times.iter().any(|x| !(0.0..=1.0).contains(x))
        {
            return Err(self.err(
                t.span(),
                "key times must increase strictly and lie in [0, 1]",
            ));
        }
        let equal = times
            .iter()
            .enumerate()
            .all(|(i, &x)| (x - i as f32 / (n - 1) as f32).abs() < 1e-6);
        if equal {
            return Ok(None);
        }
        let min_gap = times
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f32::INFINITY, f32::min);
        let steps = ((1.0 / min_gap).ceil() as usize + 1).clamp(n, MAX_TIME_STEPS);
        self.features.insert(format!(
            "unequally spaced key shapes resampled onto {steps} equal time steps"
        ));
        Ok(Some(times.clone()))
    }

    /// Places parts in the scene: bakes a fixed transform, or makes an instance for a rigid
    /// motion; applies the time range; splits static triangles off deforming parts.
    fn place(&mut self, s: &ShapeDesc, parts: Vec<Part>) -> Result<(), SceneError> {
        let fixed = match &s.transform {
            Some(t) => Some(self.trs(t)?),
            None => None,
        };
        let motion = match &s.motion {
            Some(m) if m.get_ref().is_empty() => {
                return Err(self.err(m.span(), "`motion` needs at least one transform"));
            }
            Some(m) if m.get_ref().len() > MAX_TIME_STEPS => {
                return Err(self.err(m.span(), format!("at most {MAX_TIME_STEPS} motion keys")));
            }
            Some(m) => {
                if fixed.is_some() {
                    return Err(self.err(m.span(), "give either `transform` or `motion`, not both"));
                }
                let keys = m
                    .get_ref()
                    .iter()
                    .map(|t| self.trs(t))
                    .collect::<Result<Vec<_>, _>>()?;
                Some(keys)
            }
            None => None,
        };
        let time_range = self.time_interval(&s.time_range, "time_range must be [start, end]")?;
        if time_range != (0.0, 1.0) {
            self.features.insert("geometry time range".into());
        }
        let rigid = motion
            .as_ref()
            .is_some_and(|k| k.windows(2).any(|w| w[0] != w[1]));
        if rigid {
            self.features.insert("rigid motion blur".into());
        }
        for part in parts {
            let pieces = split_static(part, s.flip_normals);
            for (mut piece, deforming) in pieces {
                if deforming {
                    self.features.insert("deformation motion blur".into());
                }
                if let Some(t) = fixed.filter(|t| *t != Trs::IDENTITY) {
                    bake(&mut piece, &t);
                }
                let (non_finite, degenerate) = clean(&mut piece);
                if non_finite + degenerate > 0 {
                    self.warnings.push(format!(
                        "{}: skipped {non_finite} triangle(s) with NaN/Inf coordinates and {degenerate} zero-area triangle(s)",
                        piece.name
                    ));
                }
                if piece.indices.is_empty() {
                    continue;
                }
                orient_to_normals(&mut piece);
                let mesh_id = self.meshes.len() as u32;
                let instance = match &motion {
                    // A motion whose keys are all equal is a fixed transform: no instance.
                    Some(keys) if rigid => {
                        self.instances.push(Instance {
                            mesh: mesh_id,
                            keys: keys.clone(),
                        });
                        Some(self.instances.len() as u32 - 1)
                    }
                    Some(keys) => {
                        if keys[0] != Trs::IDENTITY {
                            bake(&mut piece, &keys[0]);
                        }
                        None
                    }
                    None => None,
                };
                self.meshes.push(TriangleMesh {
                    indices: piece.indices,
                    keys: piece.keys,
                    time_range,
                });
                self.shading.push(MeshShading {
                    name: piece.name,
                    material: piece.material,
                    normals: piece.normals,
                    emission: piece.emission,
                    two_sided: s.two_sided,
                    light_offset: 0,
                    instance,
                });
            }
        }
        Ok(())
    }

    /// A `[start, end]` sub-interval of the normalised time [0, 1] (default: all of it).
    fn time_interval(
        &self,
        v: &Option<Spanned<[f32; 2]>>,
        what: &str,
    ) -> Result<(f32, f32), SceneError> {
        let Some(r) = v else { return Ok((0.0, 1.0)) };
        let [a, b] = *r.get_ref();
        if !(0.0..=1.0).contains(&a) || !(0.0..=1.0).contains(&b) || !(a <= b) {
            return Err(self.err(
                r.span(),
                format!("{what}, both in [0, 1] and in order; got [{a}, {b}]"),
            ));
        }
        Ok((a, b))
    }

    fn trs(&self, t: &TransformDesc) -> Result<Trs, SceneError> {
        let scale = match &t.scale {
            None => Vec3::ONE,
            Some(desc::ScaleDesc::Uniform(s)) => Vec3::splat(*s),
            Some(desc::ScaleDesc::Axes(a)) => Vec3::from(*a),
        };
        let rotation = match &t.rotate {
            None => Quat::IDENTITY,
            Some(r) => {
                let [x, y, z, deg] = *r.get_ref();
                let axis = Vec3::new(x, y, z);
                if !(axis.length_squared() > 0.0) || !deg.is_finite() || !axis.is_finite() {
                    return Err(self.err(
                        r.span(),
                        "rotate is [axis_x, axis_y, axis_z, degrees] with a non-zero axis",
                    ));
                }
                Quat::from_axis_angle(axis.normalize(), deg.to_radians())
            }
        };
        if !scale.is_finite() || scale.cmpeq(Vec3::ZERO).any() {
            return Err(SceneError::invalid(
                self.path,
                "scale must be finite and non-zero",
            ));
        }
        Ok(Trs {
            scale,
            rotation,
            translation: t.translate.map_or(Vec3::ZERO, |v| Vec3::from(v.0)),
        })
    }

    fn camera(&mut self, c: &CameraDesc, settings: &RenderSettings) -> Result<Camera, SceneError> {
        let up = c.up.map_or(Vec3::Y, |u| Vec3::from(u.0));
        let base = LookAt {
            from: Vec3::from(c.look_from.0),
            at: Vec3::from(c.look_at.0),
            up,
        };
        let bad_pose = "camera: look_from and look_at must differ, and up must not be parallel to the view direction";
        let poses = match &c.motion {
            Some(m) if m.get_ref().is_empty() || m.get_ref().len() > MAX_TIME_STEPS => {
                return Err(self.err(
                    m.span(),
                    format!("camera motion needs 1 to {MAX_TIME_STEPS} keys"),
                ));
            }
            Some(m) => m
                .get_ref()
                .iter()
                .map(|k| {
                    LookAt {
                        from: Vec3::from(k.look_from.0),
                        at: Vec3::from(k.look_at.0),
                        up: k.up.map_or(up, |u| Vec3::from(u.0)),
                    }
                    .to_trs()
                    .ok_or_else(|| self.err(m.span(), bad_pose))
                })
                .collect::<Result<Vec<_>, _>>()?,
            None => vec![base
                .to_trs()
                .ok_or_else(|| SceneError::invalid(self.path, bad_pose))?],
        };
        let fov = match &c.fov {
            Some(f) if !(*f.get_ref() > 0.0 && *f.get_ref() < 180.0) => {
                return Err(self.err(f.span(), "fov must be in (0, 180) degrees"));
            }
            Some(f) => *f.get_ref(),
            None => 40.0,
        };
        let shutter = self.time_interval(&c.shutter, "shutter must be [open, close]")?;
        let lens_radius = c.lens_radius.map_or(0.0, |r| r.0);
        if lens_radius > 0.0 {
            self.features.insert("thin lens".into());
        }
        let focus = c
            .focus_distance
            .map_or((base.at - base.from).length(), |f| f.0);
        Ok(Camera::new(
            poses,
            fov,
            (settings.width, settings.height),
            lens_radius,
            focus,
            shutter,
        ))
    }
}

fn conductor(f0: Rgb, alpha: f32) -> Bsdf {
    // Below this GGX is numerically a delta: use the exact mirror.
    if alpha < 1e-3 {
        Bsdf::Mirror(f0)
    } else {
        Bsdf::Conductor(RoughConductor { f0, alpha })
    }
}

fn glossy(kd: Rgb, ks: Rgb, alpha: f32) -> Bsdf {
    Bsdf::Glossy(Glossy {
        diffuse: Diffuse { reflectance: kd },
        specular: RoughConductor {
            f0: ks,
            alpha: alpha.max(1e-3),
        },
    })
}

fn settings(r: &desc::RenderDesc) -> RenderSettings {
    let d = RenderSettings::default();
    let (width, height) = r.resolution.as_ref().map_or((d.width, d.height), |r| {
        (r.get_ref()[0].0, r.get_ref()[1].0)
    });
    RenderSettings {
        width,
        height,
        spp: r.spp.map_or(d.spp, |s| s.0),
        max_depth: r.max_depth.map_or(d.max_depth, |m| m.0),
        seed: r.seed.unwrap_or(d.seed),
        integrator: r.integrator.unwrap_or(d.integrator),
        sampler: r.sampler.unwrap_or(d.sampler),
        roulette: r.roulette.unwrap_or(d.roulette),
        roulette_depth: r.roulette_depth.unwrap_or(d.roulette_depth),
        exposure: r.exposure.map_or(d.exposure, |e| e.0),
    }
}

/// Resamples key arrays given at increasing `times` onto equally spaced steps over [0, 1]
/// (holding the first and last key outside their range).
fn resample(keys: &[Vec<Vec3>], times: &[f32]) -> Vec<Vec<Vec3>> {
    let min_gap = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f32::INFINITY, f32::min);
    let steps = ((1.0 / min_gap).ceil() as usize + 1).clamp(keys.len(), MAX_TIME_STEPS);
    (0..steps)
        .map(|j| {
            let t = j as f32 / (steps - 1) as f32;
            let k = times.partition_point(|&x| x <= t).clamp(1, times.len() - 1) - 1;
            let w = ((t - times[k]) / (times[k + 1] - times[k])).clamp(0.0, 1.0);
            keys[k]
                .iter()
                .zip(&keys[k + 1])
                .map(|(a, b)| a.lerp(*b, w))
                .collect()
        })
        .collect()
}

/// Splits a part into its static triangles (identical in every key: one key) and its moving
/// ones; returns `(piece, deforming)` pairs. Also applies `flip` (reverse orientation).
fn split_static(mut part: Part, flip: bool) -> Vec<(Part, bool)> {
    if flip {
        for t in &mut part.indices {
            t.swap(1, 2);
        }
        if let Some(n) = &mut part.normals {
            n.iter_mut().flatten().for_each(|v| *v = -*v);
        }
    }
    if part.keys.len() < 2 {
        return vec![(part, false)];
    }
    let vertex_static: Vec<bool> = (0..part.keys[0].len())
        .map(|v| part.keys.iter().all(|k| k[v] == part.keys[0][v]))
        .collect();
    let (stat, moving): (Vec<[u32; 3]>, Vec<[u32; 3]>) = part
        .indices
        .iter()
        .partition(|t| t.iter().all(|&i| vertex_static[i as usize]));
    if moving.is_empty() {
        part.keys.truncate(1);
        if let Some(n) = &mut part.normals {
            n.truncate(1);
        }
        return vec![(part, false)];
    }
    if stat.is_empty() {
        return vec![(part, true)];
    }
    let sub = |tris: Vec<[u32; 3]>, nkeys: usize, suffix: &str| -> Part {
        let mut remap = HashMap::new();
        let mut order = Vec::new();
        let indices = tris
            .iter()
            .map(|t| {
                t.map(|i| {
                    *remap.entry(i).or_insert_with(|| {
                        order.push(i as usize);
                        order.len() as u32 - 1
                    })
                })
            })
            .collect();
        let pick = |k: &Vec<Vec3>| order.iter().map(|&i| k[i]).collect::<Vec<_>>();
        Part {
            name: format!("{}{suffix}", part.name),
            keys: part.keys.iter().take(nkeys).map(pick).collect(),
            normals: part
                .normals
                .as_ref()
                .map(|n| n.iter().take(nkeys).map(pick).collect()),
            indices,
            material: part.material,
            emission: part.emission,
        }
    };
    let n = part.keys.len();
    vec![
        (sub(stat, 1, " (static part)"), false),
        (sub(moving, n, ""), true),
    ]
}

/// Applies a fixed transform to positions and normals.
fn bake(part: &mut Part, t: &Trs) {
    let m = t.matrix();
    part.keys
        .iter_mut()
        .flatten()
        .for_each(|p| *p = m.transform_point3(*p));
    let nm = m.matrix3.inverse().transpose();
    if let Some(n) = &mut part.normals {
        n.iter_mut()
            .flatten()
            .for_each(|v| *v = Vec3::from(nm * glam::Vec3A::from(*v)).normalize_or_zero());
    }
    if m.matrix3.determinant() < 0.0 {
        // A mirroring transform flips the winding: keep the front side.
        for t in &mut part.indices {
            t.swap(1, 2);
        }
    }
}

/// Drops triangles with a non-finite vertex in any key, or zero area in every key; returns
/// the counts.
fn clean(part: &mut Part) -> (usize, usize) {
    let (mut non_finite, mut degenerate) = (0, 0);
    let keys = &part.keys;
    part.indices.retain(|t| {
        if keys
            .iter()
            .any(|k| t.iter().any(|&i| !k[i as usize].is_finite()))
        {
            non_finite += 1;
            return false;
        }
        let zero = keys.iter().all(|k| {
            let [a, b, c] = t.map(|i| k[i as usize]);
            (b - a).cross(c - a).length_squared() == 0.0
        });
        if zero {
            degenerate += 1;
        }
        !zero
    });
    if let Some(normals) = &mut part.normals {
        // Non-finite normals are replaced by "none" (the geometric normal is used).
        normals.iter_mut().flatten().for_each(|n| {
            if !n.is_finite() {
                *n = Vec3::ZERO;
            }
        });
    }
    (non_finite, degenerate)
}

/// Makes each triangle's winding agree with its vertex normals (so the winding alone
/// defines the front side, for shading and one-sided emission alike).
fn orient_to_normals(part: &mut Part) {
    let Some(normals) = &part.normals else { return };
    let (k0, n0) = (&part.keys[0], &normals[0]);
    for t in &mut part.indices {
        let [a, b, c] = t.map(|i| k0[i as usize]);
        let face = (b - a).cross(c - a);
        let avg = n0[t[0] as usize] + n0[t[1] as usize] + n0[t[2] as usize];
        if face.dot(avg) < 0.0 {
            t.swap(1, 2);
        }
    }
}

/// Collects emissive triangles and their selection weights (power).
fn build_lights(
    geometry: &SceneGeometry,
    shading: &mut [MeshShading],
    environment: Option<Rgb>,
) -> Lights {
    let mut triangles = Vec::new();
    let mut powers = Vec::new();
    for (m, (mesh, s)) in geometry.meshes.iter().zip(shading.iter_mut()).enumerate() {
        let Some(le) = s.emission else { continue };
        s.light_offset = triangles.len() as u32;
        let place = s
            .instance
            .map(|i| geometry.instances[i as usize].transform_at(0.5).matrix());
        for prim in 0..mesh.indices.len() as u32 {
            let mut tri = mesh.triangle_at(prim, 0.5);
            if let Some(m) = place {
                tri = tri.map(|p| m.transform_point3(p));
            }
            let shape = TriangleShape::new(tri);
            let area = shape.area;
            let sides = if s.two_sided { 2.0 } else { 1.0 };
            let moves = mesh.is_deforming() || s.instance.is_some();
            triangles.push(LightTriangle {
                mesh: m as u32,
                prim,
                fixed: (!moves).then_some(shape),
            });
            powers.push(std::f32::consts::PI * area * luminance(le) * sides);
        }
    }
    let env = environment.filter(|e| e.max_element() > 0.0).map(|le| {
        let b = geometry.bounds();
        let radius = if b.is_empty() {
            1.0
        } else {
            0.5 * b.diagonal().length().max(1e-6)
        };
        (le, environment_power(le, radius))
    });
    Lights::new(triangles, &powers, env)
}
