//! Scene loading: TOML description → validated, built [`Scene`].
//!
//! Parsing and building are separate: [`desc`](super::desc) is pure data; this module
//! resolves names and files (relative to the scene file), converts MTL materials, bakes
//! fixed transforms, maps motion onto equally spaced time steps, splits static parts off
//! deforming meshes, and builds the light distribution. Every error names the scene file
//! (or mesh file) and the line and column of the offending value.
//!
//! One [`Builder`] carries the state; its steps live by concern: `materials` (scene
//! materials and MTL mapping), `meshes` (shapes, mesh files, cleaning), `motion`
//! (transforms, motion keys, time ranges), `camera` (camera and render settings) and
//! `lights` (emitters and the environment).

mod camera;
mod instances;
mod lights;
mod materials;
mod meshes;
mod motion;
mod parts;
mod transforms;

use super::desc::{PrototypeDesc, SceneDesc, FORMAT_VERSION};
use super::error::SceneError;
use super::{MeshShading, Scene, SceneInfo};
use crate::accel::SceneGeometry;
use crate::material::{Material, SurfaceMaps};
use crate::math::Rgb;
use crate::texture::TextureCache;
use glam::{Vec2, Vec3};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// The built-in default scene (the Cornell box as quads), embedded in the binary so that
/// `ember render` works anywhere.
pub const BUILTIN_CORNELL_BOX: &str = include_str!("../../../../scenes/cornell-box.toml");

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
        surface_maps: Vec::new(),
        // Levels only when a lookup may read them.
        textures: TextureCache::new(
            desc.render.texture_filter.as_ref().map(|f| f.0)
                != Some(crate::texture::TextureFilter::Bilinear),
        ),
        material_names: Vec::new(),
        by_name: HashMap::new(),
        geometry: SceneGeometry::default(),
        shading: Vec::new(),
        prototype_descs: &desc.prototypes,
        prototype_ids: HashMap::new(),
        in_prototype: None,
        warnings: Vec::new(),
        features: BTreeSet::new(),
        files: Vec::new(),
    };
    b.build(&desc)
}

struct Builder<'a> {
    path: &'a Path,
    text: &'a str,
    dir: PathBuf,
    materials: Vec<Material>,
    /// Parallel to `materials`.
    surface_maps: Vec<SurfaceMaps>,
    textures: TextureCache,
    material_names: Vec<String>,
    by_name: HashMap<String, u32>,
    /// Meshes, prototypes and instances as they are built.
    geometry: SceneGeometry,
    shading: Vec<MeshShading>,
    /// The scene's `[prototypes]`, built when first instanced.
    prototype_descs: &'a BTreeMap<String, PrototypeDesc>,
    /// Prototypes built so far, by name.
    prototype_ids: HashMap<String, u32>,
    /// The prototype whose shapes are being built, if any.
    in_prototype: Option<String>,
    warnings: Vec<String>,
    features: BTreeSet<String>,
    /// Files read besides the scene file (for [`Scene::content_hash`]).
    files: Vec<PathBuf>,
}

/// Geometry of one part of a shape before placement.
struct Part {
    name: String,
    keys: Vec<Vec<Vec3>>,
    normals: Option<Vec<Vec<Vec3>>>,
    /// Per-vertex texture coordinates (shared by all keys).
    uvs: Option<Vec<Vec2>>,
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

    fn build(mut self, desc: &SceneDesc) -> Result<Scene, SceneError> {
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
            let (material, maps) = self.material(name, m)?;
            self.add_material(name.clone(), material, maps);
        }
        for shape in &desc.shapes {
            self.shape(shape)?;
        }
        for name in desc.prototypes.keys() {
            if !self.prototype_ids.contains_key(name) {
                self.warnings
                    .push(format!("prototype `{name}` is never instanced (not built)"));
            }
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
        let settings = camera::settings(&desc.render);
        let mut camera = self.camera(&desc.camera, &settings)?;
        let animation = self.animation(desc.animation.as_ref(), &desc.camera)?;
        if let Some(a) = animation {
            // Frame 0 until the caller picks another (Scene::set_frame).
            let (open, close) = a.shutter(0);
            camera.set_shutter(open, close);
            self.features
                .insert(format!("animation ({} frames)", a.frames));
        }
        if camera.is_moving() {
            self.features.insert("camera motion".into());
        }
        let environment = match &desc.environment {
            Some(e) => Some(self.environment(e)?),
            None => None,
        };
        let geometry = self.geometry;
        let mut shading = self.shading;
        let lights = lights::build(&geometry, &mut shading, environment, settings.light_choice);
        if lights.is_empty() {
            self.warnings.push(
                "the scene has no lights (no emitters and a black or absent environment): the image will be black".into(),
            );
        }
        if geometry.triangle_count() == 0 {
            self.warnings.push("the scene has no triangles".into());
        }
        if !self.textures.is_empty() {
            self.features.insert("image textures".into());
        }
        if geometry.meshes.iter().any(|m| m.alpha.is_some()) {
            self.features.insert("alpha cut-outs".into());
        }
        if self.surface_maps.iter().any(|m| m.normal.is_some()) {
            self.features.insert("normal or bump maps".into());
        }
        // Textures are part of the scene's content (farm pieces and checkpoints hash them).
        self.files.extend(self.textures.paths().iter().cloned());
        let info = SceneInfo {
            material_names: self.material_names,
            warnings: self.warnings,
            features: self.features.into_iter().collect(),
            text_hash: *blake3::hash(self.text.as_bytes()).as_bytes(),
            files: self.files,
            textures: self.textures.len(),
            texture_bytes: self.textures.bytes(),
        };
        let mut scene = Scene {
            animation,
            geometry,
            shading,
            materials: self.materials,
            surface_maps: self.surface_maps,
            lights,
            camera,
            settings: settings.clone(),
            info,
        };
        scene.set_resolution(settings.width, settings.height);
        Ok(scene)
    }
}
