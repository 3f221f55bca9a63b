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
    #[inline(always)]
    pub fn sample(&self, wo: Vec3, uc: f32) -> Option<BsdfSample> {
        let (sample, valid) = self.sample_always(wo, uc);
        valid.then_some(sample)
    }

    /// [`SmoothDielectric::sample`] as a (sample, valid) pair whose values are computed
    /// either way, both branches and then a select: the lane kernel's form (see
    /// [`super::RoughConductor::sample_always`]). Invalid for `wo` in the surface plane.
    #[inline(always)]
    pub fn sample_always(&self, wo: Vec3, uc: f32) -> (BsdfSample, bool) {
        let r = fresnel::dielectric(wo.z, self.eta);
        let t = 1.0 - r;
        let reflect = (uc < r) | (t <= 0.0);
        let wi_r = Vec3::new(-wo.x, -wo.y, wo.z);
        let reflection = BsdfSample {
            f: Rgb::splat(r / wi_r.z.abs()),
            wi: wi_r,
            pdf: r,
            specular: true,
            transmission: false,
        };
        // Refraction (Snell), with the interface oriented towards wo.
        let outside = wo.z > 0.0;
        let eta = if outside { self.eta } else { 1.0 / self.eta };
        let cos_i = if outside { wo.z } else { -wo.z };
        let n_sign = if outside { 1.0 } else { -1.0 };
        let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (eta * eta);
        // (Total internal reflection, sin²θt ≥ 1, has F = 1 and so reflects: the clamp
        // only keeps the unused refraction finite.)
        let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
        let wi_t = (-wo / eta + Vec3::Z * n_sign * (cos_i / eta - cos_t)).normalize();
        // Radiance is compressed by η² entering the denser medium.
        let refraction = BsdfSample {
            f: Rgb::splat(t / (eta * eta) / wi_t.z.abs()),
            wi: wi_t,
            pdf: t,
            specular: true,
            transmission: true,
        };
        let valid = (wo.z != 0.0) & (reflect | (sin2_t < 1.0));
        (if reflect { reflection } else { refraction }, valid)
    }
}
