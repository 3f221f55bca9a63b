//! Rough conductor (GGX with Schlick's Fresnel); see [`crate::bsdf::RoughConductor`].
//!
//! ```toml
//! [materials.metal]
//! type = "conductor"
//! f0 = [0.95, 0.64, 0.54]   # normal-incidence reflectance, default 0.9
//! roughness = 0.2           # GGX alpha, default 0.2; below 1e-3 a perfect mirror
//! ```

use super::Param;
use crate::bsdf::{Bsdf, RoughConductor};
use crate::math::Rgb;
use crate::texture::TextureLookup;

/// Below this GGX alpha the lobe is numerically a delta: the exact mirror is used.
pub const MIN_ALPHA: f32 = 1e-3;

/// A rough metal.
#[derive(Clone, Debug)]
pub struct ConductorMaterial {
    /// Normal-incidence reflectance (Schlick's F0).
    pub f0: Param<Rgb>,
    /// GGX alpha in [0, 1].
    pub alpha: Param<f32>,
}

impl ConductorMaterial {
    /// The scene-file keys this material takes.
    pub const KEYS: &'static [&'static str] = &["f0", "roughness"];

    /// The BSDF where `at` reads the textures.
    #[inline]
    pub fn bsdf(&self, at: TextureLookup) -> Bsdf {
        bsdf(self.f0.eval(at), self.alpha.eval(at))
    }

    pub(super) fn constant_bsdf(&self) -> Option<Bsdf> {
        Some(bsdf(self.f0.constant()?, self.alpha.constant()?))
    }
}

fn bsdf(f0: Rgb, alpha: f32) -> Bsdf {
    if alpha < MIN_ALPHA {
        Bsdf::Mirror(f0)
    } else {
        Bsdf::Conductor(RoughConductor { f0, alpha })
    }
}
