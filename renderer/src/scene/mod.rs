//! The built scene: geometry for the accelerators, shading data per mesh, materials,
//! lights, camera and render settings; and the reconstruction of a shading point from a
//! backend's [`Hit`], done once here so that both backends shade identically.

pub mod desc;
pub mod error;
mod load;
pub mod obj;
pub mod ply;
mod shapes;

pub use crate::interaction::Interaction;
pub use desc::{IntegratorKind, RouletteKind};
pub use error::{Location, SceneError};
pub use load::{builtin_cornell_box, load_scene, load_scene_str, BUILTIN_CORNELL_BOX};

use crate::accel::SceneGeometry;
use crate::bsdf::Bsdf;
use crate::camera::Camera;
use crate::geometry::{vertex_at, Hit, Ray};
use crate::interaction::{
    hit_point, interpolated_normal, oriented_normals, surface_uv, winding_normal,
};
use crate::light::Lights;
use crate::material::{Material, SurfaceMaps};
use crate::math::Rgb;
use crate::motion::Trs;
use crate::sampler::SamplerKind;
use crate::spawn::SurfacePoint;
use glam::{Vec2, Vec3};

/// Render settings after defaults (and after any CLI overrides the caller applies).
#[derive(Clone, Debug)]
pub struct RenderSettings {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Maximum path length in segments, the camera ray included.
    pub max_depth: u32,
    /// Sampler seed.
    pub seed: u64,
    /// Estimator.
    pub integrator: IntegratorKind,
    /// Sample sequence.
    pub sampler: SamplerKind,
    /// Russian roulette policy.
    pub roulette: RouletteKind,
    /// Segments before roulette may end a path ([`DEFAULT_ROULETTE_DEPTH`] unless set).
    pub roulette_depth: u32,
    /// Exposure in stops, for display outputs.
    pub exposure: f32,
    /// Material texture filtering (MIP levels are built only for `Mip`).
    pub texture_filter: crate::texture::TextureFilter,
    /// How the light sampled at each vertex is chosen (as asked: [`Lights::sampler`] says
    /// what the scene's lights resolved it to).
    pub light_choice: crate::light::LightChoice,
}

/// Path segments before Russian roulette may end a path, by default: chosen by measured
/// efficiency, 1/(relMSE × time) (README, "Speed against error"). On the four benchmark
/// scenes, after 4 segments is 1.08–1.11× as efficient as after 3 on the Cornell box, the
/// bunny and Sponza and 0.94× on the conference room, and after 5 is 0.85–1.15×; on the
/// small scenes in `scenes/` both are within noise of 3 except under a sky (1.36×, 1.67×).
/// A marginal choice: single figures move by about ±10 % from run to run.
pub const DEFAULT_ROULETTE_DEPTH: u32 = 4;

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 512,
            height: 512,
            spp: 64,
            max_depth: 16,
            seed: 0,
            integrator: IntegratorKind::Mis,
            sampler: SamplerKind::default(),
            roulette: RouletteKind::Throughput,
            roulette_depth: DEFAULT_ROULETTE_DEPTH,
            exposure: 0.0,
            texture_filter: crate::texture::TextureFilter::Mip,
            light_choice: crate::light::LightChoice::Spatial,
        }
    }
}

/// Per-mesh data used for shading (parallel to [`SceneGeometry::meshes`]).
#[derive(Clone, Debug)]
pub struct MeshShading {
    /// Name for summaries.
    pub name: String,
    /// Index into [`Scene::materials`].
    pub material: u32,
    /// Per-vertex normals per time step (same layout as the mesh's keys), if given.
    pub normals: Option<Vec<Vec<Vec3>>>,
    /// Emitted radiance, if the mesh is an area light.
    pub emission: Option<Rgb>,
    /// Whether emission leaves both faces.
    pub two_sided: bool,
    /// Per-vertex texture coordinates, if given (they do not move).
    pub uvs: Option<Vec<Vec2>>,
    /// Index of this mesh's first triangle light in [`Scene::lights`] (emitters only).
    pub light_offset: Option<u32>,
    /// The instance placing this mesh when it is a rigidly moving shape of its own (its
    /// one-mesh prototype has this one instance). None for world-space meshes and for the
    /// meshes of `[prototypes]`, which many instances place: hits say which
    /// ([`Hit::instance`]).
    pub instance: Option<u32>,
}

/// What the scene uses, for summaries (`ember check`) and for "model only what is needed".
#[derive(Clone, Debug, Default)]
pub struct SceneInfo {
    /// Named materials in use.
    pub material_names: Vec<String>,
    /// Warnings produced while loading (one line each).
    pub warnings: Vec<String>,
    /// Features used (e.g. "thin lens", "deformation motion blur").
    pub features: Vec<String>,
    /// The BLAKE3 hash of the scene file's text.
    pub text_hash: [u8; 32],
    /// Every other file the scene read (meshes, MTL files, textures), in reading order.
    pub files: Vec<std::path::PathBuf>,
    /// Image files decoded (each once).
    pub textures: usize,
    /// Bytes of texels they hold (8-bit images at one byte per channel).
    pub texture_bytes: u64,
}

/// A loaded, ready-to-render scene (without acceleration structure).
#[derive(Clone, Debug)]
pub struct Scene {
    /// Triangles for the accelerators.
    pub geometry: SceneGeometry,
    /// Shading data per mesh.
    pub shading: Vec<MeshShading>,
    /// Materials.
    pub materials: Vec<Material>,
    /// Alpha and normal maps per material (parallel to `materials`).
    pub surface_maps: Vec<SurfaceMaps>,
    /// Lights and their sampling distribution.
    pub lights: Lights,
    /// The camera.
    pub camera: Camera,
    /// Settings.
    pub settings: RenderSettings,
    /// Summary data.
    pub info: SceneInfo,
    /// The frames of an `[animation]` (None: a still).
    pub animation: Option<crate::motion::Animation>,
}

impl Scene {
    /// The scene's content hash (BLAKE3, hex): of the scene file's text and the bytes of
    /// every file it read, in reading order, each prefixed by its length (paths are left
    /// out, so a farm node that mounts the files elsewhere agrees). The files are read
    /// again, so this costs a pass over them: only pieces and checkpoints ask for it.
    pub fn content_hash(&self) -> Result<String, SceneError> {
        let mut h = blake3::Hasher::new();
        h.update(&self.info.text_hash);
        for f in &self.info.files {
            let bytes = std::fs::read(f).map_err(|source| SceneError::Io {
                path: f.clone(),
                source,
            })?;
            h.update(&(bytes.len() as u64).to_le_bytes());
            h.update(&bytes);
        }
        Ok(h.finalize().to_hex().to_string())
    }
}

impl Scene {
    /// The object-to-world transform of instance `instance` at `time` (None: world space).
    pub fn instance_transform(&self, instance: Option<u32>, time: f32) -> Option<Trs> {
        Some(self.geometry.instances[instance? as usize].transform_at(time))
    }

    /// Reconstructs the shading point of `hit` on `ray` (pbrt-v4's triangle interaction):
    /// the point from barycentrics with its error bound, normals at the ray's time,
    /// texture coordinates and their derivatives; in object space for an instance's hit
    /// (prototype mesh and triangle), then placed by the hit's instance.
    #[inline(always)]
    pub fn interaction(&self, ray: &Ray, hit: &Hit) -> Interaction {
        let time = ray.clamped_time();
        let mesh = &self.geometry.meshes[hit.mesh as usize];
        let shading = &self.shading[hit.mesh as usize];
        let [p0, p1, p2] = mesh.triangle_at(hit.prim, time);
        let (b1, b2) = (hit.b1, hit.b2);
        let (mut p, mut p_error) = hit_point([p0, p1, p2], b1, b2);
        let mut ng = winding_normal([p0, p1, p2]);
        let idx = mesh.indices[hit.prim as usize];
        let mut ns = match &shading.normals {
            Some(keys) => {
                let key = mesh.key_at(time);
                let n = idx.map(|i| vertex_at(keys, key, i));
                interpolated_normal(n, b1, b2)
            }
            None => Vec3::ZERO,
        };
        let (uv, mut dpdu, mut dpdv) =
            surface_uv(shading.uvs.as_deref(), idx, [p0, p1, p2], b1, b2);
        if let Some(t) = self.instance_transform(hit.instance, time) {
            let placed = t.placement();
            (p, p_error) = placed.point_with_error(p, p_error);
            ng = placed.normal(ng);
            ns = placed.normal(ns);
            dpdu = placed.vector(dpdu);
            dpdv = placed.vector(dpdv);
        }
        // The winding defines the front side (the loader orients windings to agree with
        // given normals); the shading normal is kept on the same side.
        let (ng, mut ns) = oriented_normals(ng, ns, || -ray.d.normalize());
        if let Some(map) = &self.surface_maps[shading.material as usize].normal {
            // The map's normal, kept on the front side like the interpolated one.
            ns = map.shading_normal(ns, ng, uv, dpdu, dpdv);
        }
        Interaction {
            sp: SurfacePoint { p, p_error, n: ng },
            ns,
            time,
            uv,
            dpdu,
            dpdv,
            uv_footprint: 0.0,
            mesh: hit.mesh,
            prim: hit.prim,
        }
    }

    /// Radiance emitted by the surface at `it` towards `wo` (unit, pointing away).
    pub fn emitted(&self, it: &Interaction, wo: Vec3) -> Rgb {
        let s = &self.shading[it.mesh as usize];
        match s.emission {
            Some(le) if s.two_sided || wo.dot(it.sp.n) > 0.0 => le,
            _ => Rgb::ZERO,
        }
    }

    /// The BSDF at `it`: its mesh's material evaluated there.
    pub fn bsdf(&self, it: &Interaction) -> Bsdf {
        self.bsdf_as(it)
    }

    /// The scattering model `B` of the material at `it` ([`Scene::bsdf`] for the enum).
    #[inline]
    pub fn bsdf_as<B: crate::material::MaterialModel>(&self, it: &Interaction) -> B {
        B::from_material(
            &self.materials[self.shading[it.mesh as usize].material as usize],
            it.lookup(),
        )
    }

    /// Solid-angle density with which light sampling from `from` would have produced the
    /// point `it` (found from `from` by BSDF sampling): 0 unless `it` is on an emitter.
    pub fn light_pdf(&self, from: &SurfacePoint, it: &Interaction) -> f32 {
        match self.shading[it.mesh as usize].light_offset {
            Some(first) => self
                .lights
                .pdf_triangle(&self.geometry, from, first + it.prim, it),
            None => 0.0,
        }
    }

    /// Frames in the scene: the animation's, or 1 for a still.
    pub fn frames(&self) -> u32 {
        self.animation.map_or(1, |a| a.frames)
    }

    /// Renders frame `k` from now on: the camera's shutter becomes the frame's
    /// ([`crate::motion::Animation::shutter`]). A still has only frame 0.
    pub fn set_frame(&mut self, k: u32) -> Result<(), String> {
        if k >= self.frames() {
            return Err(match self.animation {
                Some(a) => format!(
                    "frame {k} is past the animation's {} frames (0..{})",
                    a.frames, a.frames
                ),
                None => format!("frame {k}: the scene has no [animation], only frame 0"),
            });
        }
        if let Some(a) = self.animation {
            let (open, close) = a.shutter(k);
            self.camera.set_shutter(open, close);
        }
        Ok(())
    }

    /// Chooses the light sampled at each vertex as `choice` asks (the setting and the
    /// lights' sampler together).
    pub fn set_light_choice(&mut self, choice: crate::light::LightChoice) {
        self.settings.light_choice = choice;
        self.lights.set_choice(choice);
    }

    /// Sets the image size (the camera's aspect ratio follows).
    pub fn set_resolution(&mut self, width: u32, height: u32) {
        self.settings.width = width;
        self.settings.height = height;
        self.camera.set_resolution(width, height);
    }

    /// Bytes of mesh data the scene holds: positions of every key, triangle indices,
    /// shading normals, texture coordinates, and the alpha masks' per-corner copies of them.
    pub fn mesh_bytes(&self) -> u64 {
        let vec3 = std::mem::size_of::<Vec3>() as u64;
        let geometry: u64 = self
            .geometry
            .meshes
            .iter()
            .map(|m| {
                m.keys.iter().map(|k| k.len() as u64 * vec3).sum::<u64>()
                    + m.indices.len() as u64 * 12
            })
            .sum();
        let normals: u64 = self
            .shading
            .iter()
            .filter_map(|s| s.normals.as_ref())
            .flatten()
            .map(|k| k.len() as u64 * vec3)
            .sum();
        let uvs: u64 = self
            .shading
            .iter()
            .filter_map(|s| s.uvs.as_ref())
            .map(|u| u.len() as u64 * std::mem::size_of::<Vec2>() as u64)
            .sum();
        let alpha: u64 = self
            .geometry
            .meshes
            .iter()
            .filter_map(|m| m.alpha.as_ref())
            .map(|a| a.bytes())
            .sum();
        geometry + normals + uvs + alpha
    }

    /// Estimated bytes that building the acceleration structure and rendering still need
    /// (the loaded meshes are already in memory): the accelerator's copy of the vertices
    /// and indices, its BVH (80 bytes per triangle and time step: Embree 3.13.5 and 4.3.3
    /// hold 62–72 bytes per triangle of BVH after a static build, at every build quality,
    /// on icospheres of 5 120 to 81 920 triangles and a 20 000-triangle grid; the Rust BVH
    /// about 56; Embree's motion-blur BVH holds less per step, but the Rust BVH's time
    /// slices of a deforming mesh hold more: 13.3 MB for 20 000 triangles through 4 keys,
    /// against 7.3 MB estimated), and the film (48 bytes per pixel). Used to refuse a
    /// scene too large for the machine before building it.
    pub fn memory_estimate(&self) -> u64 {
        let mut bytes = 0u64;
        for m in &self.geometry.meshes {
            let verts = m.keys.first().map_or(0, Vec::len) as u64;
            let steps = m.keys.len() as u64;
            let tris = m.indices.len() as u64;
            bytes += steps * verts * 16 + tris * 12 + tris * steps * 80;
        }
        // A prototype's meshes are counted once above; each instance adds its record
        // (measured 190–650 bytes across the scene and either backend; README,
        // "Instancing").
        bytes += self.geometry.instances.len() as u64 * 1024;
        bytes + self.settings.width as u64 * self.settings.height as u64 * 48
    }

    /// Whether anything moves (geometry or camera).
    pub fn has_motion(&self) -> bool {
        self.camera.is_moving()
            || self
                .geometry
                .meshes
                .iter()
                .any(|m| m.is_deforming() || m.time_range != (0.0, 1.0))
            || self.geometry.instances.iter().any(|i| i.is_moving())
    }
}
