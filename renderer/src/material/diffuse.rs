//! Lambertian diffuse.
//!
//! ```toml
//! [materials.white]
//! type = "diffuse"
//! reflectance = [0.7, 0.7, 0.7]   # default 0.5
//! ```

use super::Param;
use crate::bsdf::{Bsdf, Diffuse};
use crate::interaction::Interaction;
use crate::math::Rgb;

/// A Lambertian surface.
#[derive(Clone, Debug)]
pub struct DiffuseMaterial {
    /// Albedo in [0, 1].
    pub reflectance: Param<Rgb>,
}

impl DiffuseMaterial {
    /// The scene-file keys this material takes.
    pub const KEYS: &'static [&'static str] = &["reflectance"];

    /// The BSDF at `it`.
    #[inline]
    pub fn bsdf(&self, it: &Interaction) -> Bsdf {
        Bsdf::Diffuse(self.diffuse(it))
    }

    /// The Lambertian BSDF at `it`, without the enum.
    #[inline]
    pub fn diffuse(&self, it: &Interaction) -> Diffuse {
        Diffuse {
            reflectance: self.reflectance.eval(it),
        }
    }

    pub(super) fn constant_bsdf(&self) -> Option<Bsdf> {
        Some(Bsdf::Diffuse(Diffuse {
            reflectance: self.reflectance.constant()?,
        }))
    }
}
