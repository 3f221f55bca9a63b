//! What a scene uses, read once per tile, so that the engines leave out what it does not:
//! the kernels are specialised on it (monomorphised), and features the scene lacks cost
//! nothing per sample.

use crate::material::Material;
use crate::scene::Scene;
use crate::texture::TextureFilter;

/// The scene features the engines specialise on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneFeatures {
    /// Every material is Lambertian diffuse: the wavefront engine then shades with
    /// [`crate::bsdf::Diffuse`] alone instead of the [`crate::bsdf::Bsdf`] enum, so no
    /// call switches over material kinds (same arithmetic, same image).
    pub diffuse_only: bool,
    /// The spread angle (radians) of camera ray cones: the camera's pixel spread when
    /// MIP-mapping is on and some material reads a texture, else 0, which makes every
    /// lookup the bilinear one and skips the cone arithmetic at each vertex.
    pub cone_spread: f32,
}

impl SceneFeatures {
    /// The features of `scene` (a pass over its materials).
    pub fn of(scene: &Scene) -> SceneFeatures {
        let diffuse_only = scene
            .materials
            .iter()
            .all(|m| matches!(m, Material::Diffuse(_)));
        // A material with a texture parameter has no constant BSDF.
        let textured = scene.materials.iter().any(|m| m.constant_bsdf().is_none());
        let cone_spread = match scene.settings.texture_filter {
            TextureFilter::Mip if textured => scene.camera.pixel_spread(),
            _ => 0.0,
        };
        SceneFeatures {
            diffuse_only,
            cone_spread,
        }
    }
}
