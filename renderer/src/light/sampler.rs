//! Choosing which light to sample.

use super::Light;
use crate::math::AliasTable;
use crate::spawn::SurfacePoint;
use std::f32::consts::PI;

/// Picks a light for a receiving point. The receiver is part of the interface so that a
/// spatial (many-light) sampler can implement it; implementations must agree between
/// `sample` and `pmf`.
pub trait LightSampler {
    /// A light index, its probability, and `u` made uniform in [0, 1) again given that
    /// choice (so that it can also sample the point on the light), from one uniform
    /// number `u`.
    fn sample(&self, receiver: &SurfacePoint, u: f32) -> Option<(u32, f32, f32)>;
    /// The probability that [`LightSampler::sample`] picks `light` for `receiver`.
    fn pmf(&self, receiver: &SurfacePoint, light: u32) -> f32;
}

/// Chooses lights in proportion to their emitted power, with an alias table (O(1) per
/// choice), independently of the receiver.
#[derive(Clone, Debug, Default)]
pub struct PowerLightSampler {
    table: AliasTable,
}

impl PowerLightSampler {
    /// The sampler for `lights` in a scene of bounding radius `radius` (which sets the
    /// environment's share: the power it delivers into the scene).
    pub fn new(lights: &[Light], radius: f32) -> PowerLightSampler {
        let weights: Vec<f32> = lights
            .iter()
            .map(|l| match l {
                Light::Triangle(t) => t.power(),
                Light::Environment(e) => e.power(radius),
            })
            .collect();
        PowerLightSampler {
            table: AliasTable::new(&weights),
        }
    }

    /// Whether no light has power.
    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }
}

impl LightSampler for PowerLightSampler {
    fn sample(&self, _: &SurfacePoint, u: f32) -> Option<(u32, f32, f32)> {
        let (i, remapped) = self.table.sample_remapped(u)?;
        Some((i as u32, self.table.pmf(i), remapped))
    }

    fn pmf(&self, _: &SurfacePoint, light: u32) -> f32 {
        self.table.pmf(light as usize)
    }
}

/// Power of a uniform emitter of radiance luminance `lum` over `area` (one face):
/// π·A·L.
pub(super) fn area_power(area: f32, lum: f32) -> f32 {
    PI * area * lum
}

/// Power weight of an infinite light of luminance `lum`: π·R²·L, R the scene's bounding
/// radius (pbrt's estimate of the power it delivers into the scene).
pub(super) fn infinite_power(lum: f32, radius: f32) -> f32 {
    PI * radius * radius * lum
}
