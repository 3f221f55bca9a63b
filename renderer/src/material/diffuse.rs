//! Lambertian diffuse.
//!
//! ```toml
//! [materials.white]
//! type = "diffuse"
//! reflectance = [0.7, 0.7, 0.7]   # default 0.5
//! ```

use super::Param;
use crate::bsdf::{Bsdf, Diffuse};
use crate::math::Rgb;
use crate::texture::TextureLookup;

/// A Lambertian surface.
#[derive(Clone, Debug)]
pub struct DiffuseMaterial {
    /// Albedo in [0, 1].
    pub reflectance: Param<Rgb>,
}

impl DiffuseMaterial {
    /// The scene-file keys this material takes.
    pub const KEYS: &'static [&'static str] = &["reflectance"];

    /// The BSDF where `at` reads the textures.
    #[inline]
    pub fn bsdf(&self, at: TextureLookup) -> Bsdf {
        Bsdf::Diffuse(self.diffuse(at))
    }

    /// The Lambertian BSDF where `at` reads the textures, without the enum.
    #[inline]
    pub fn diffuse(&self, at: TextureLookup) -> Diffuse {
        Diffuse {
            reflectance: self.reflectance.eval(at),
        }
    }

    pub(super) fn constant_bsdf(&self) -> Option<Bsdf> {
        Some(Bsdf::Diffuse(Diffuse {
            reflectance: self.reflectance.constant()?,
        }))
    }
}
