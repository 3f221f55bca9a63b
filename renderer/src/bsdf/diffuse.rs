//! Lambertian reflection, sampled by the cosine-weighted hemisphere.
//!
//! ```toml
//! [materials.white]
//! type = "diffuse"
//! reflectance = [0.73, 0.73, 0.73]
//! ```

use super::BsdfSample;
use crate::math::{cosine_hemisphere_pdf, sample_cosine_hemisphere, Rgb};
use glam::{Vec2, Vec3};
use std::f32::consts::FRAC_1_PI;

/// Lambertian reflector with albedo `reflectance` (each channel in [0, 1]).
#[derive(Clone, Copy, Debug)]
pub struct Diffuse {
    /// Albedo.
    pub reflectance: Rgb,
}

impl Diffuse {
    /// `R/π` when both directions are above the surface (`wo.z > 0` is assumed).
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        if wo.z > 0.0 && wi.z > 0.0 {
            self.reflectance * FRAC_1_PI
        } else {
            Rgb::ZERO
        }
    }

    /// `cos θi/π` above the surface.
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if wo.z > 0.0 {
            cosine_hemisphere_pdf(wi.z)
        } else {
            0.0
        }
    }

    /// A cosine-weighted direction.
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        let wi = sample_cosine_hemisphere(u);
        let pdf = cosine_hemisphere_pdf(wi.z);
        // One test after every value (the lane kernel runs this across lanes).
        let sample = BsdfSample {
            f: self.reflectance * FRAC_1_PI,
            wi,
            pdf,
            specular: false,
            transmission: false,
        };
        (!(pdf <= 0.0) & !(wo.z <= 0.0)).then_some(sample)
    }
}
