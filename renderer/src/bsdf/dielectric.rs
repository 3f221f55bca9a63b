//! Smooth dielectric (glass, water): Fresnel-weighted specular reflection and refraction.
//!
//! ```toml
//! [materials.glass]
//! type = "dielectric"
//! eta = 1.5     # index of refraction inside over outside
//! ```

use super::fresnel;
use super::BsdfSample;
use crate::math::Rgb;
use glam::Vec3;

/// A smooth interface with relative index `eta` (inside / outside; the shading normal
/// points outside).
#[derive(Clone, Copy, Debug)]
pub struct SmoothDielectric {
    /// Relative index of refraction, > 0.
    pub eta: f32,
}

impl SmoothDielectric {
    /// Chooses reflection with probability `F` and refraction with `1 - F`.
    pub fn sample(&self, wo: Vec3, uc: f32) -> Option<BsdfSample> {
        if wo.z == 0.0 {
            return None;
        }
        let r = fresnel::dielectric(wo.z, self.eta);
        let t = 1.0 - r;
        if uc < r || t <= 0.0 {
            let wi = Vec3::new(-wo.x, -wo.y, wo.z);
            return Some(BsdfSample {
                f: Rgb::splat(r / wi.z.abs()),
                wi,
                pdf: r,
                specular: true,
                transmission: false,
            });
        }
        // Refraction (Snell), with the interface oriented towards wo.
        let (eta, cos_i, n_sign) = if wo.z > 0.0 {
            (self.eta, wo.z, 1.0)
        } else {
            (1.0 / self.eta, -wo.z, -1.0)
        };
        let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (eta * eta);
        if sin2_t >= 1.0 {
            return None; // unreachable: F = 1 there
        }
        let cos_t = (1.0 - sin2_t).sqrt();
        let wi = -wo / eta + Vec3::Z * n_sign * (cos_i / eta - cos_t);
        let wi = wi.normalize();
        // Radiance is compressed by η² entering the denser medium.
        Some(BsdfSample {
            f: Rgb::splat(t / (eta * eta) / wi.z.abs()),
            wi,
            pdf: t,
            specular: true,
            transmission: true,
        })
    }
}
