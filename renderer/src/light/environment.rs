//! The environment: radiance arriving from infinitely far away.

use super::sampler::infinite_power;
use super::{LightPoint, LightSample};
use crate::math::luminance;
use crate::math::{sample_uniform_sphere, Rgb};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// Light from every direction, `radiance(dir)` arriving along `-dir`.
#[derive(Clone, Debug)]
pub enum Environment {
    /// The same radiance from every direction, sampled uniformly over the sphere.
    Constant(Rgb),
}

impl Environment {
    /// Whether it emits nothing (and so is not a light).
    pub fn is_black(&self) -> bool {
        match self {
            Environment::Constant(le) => !(le.max_element() > 0.0),
        }
    }

    /// The radiance, if it is the same from every direction.
    pub fn constant_radiance(&self) -> Option<Rgb> {
        match self {
            Environment::Constant(le) => Some(*le),
        }
    }

    /// Radiance arriving along `-dir` (`dir` unit, pointing away from the scene).
    pub fn radiance(&self, _dir: Vec3) -> Rgb {
        match self {
            Environment::Constant(le) => *le,
        }
    }

    /// Power weight for light selection in a scene of bounding radius `radius`.
    pub fn power(&self, radius: f32) -> f32 {
        match self {
            Environment::Constant(le) => infinite_power(luminance(*le), radius),
        }
    }

    /// A direction towards the environment; `pmf` is the probability it was chosen.
    pub fn sample(&self, pmf: f32, u: Vec2) -> LightSample {
        match self {
            Environment::Constant(le) => LightSample {
                le: *le,
                wi: sample_uniform_sphere(u),
                pdf: pmf / (4.0 * PI),
                point: LightPoint::Infinite,
            },
        }
    }

    /// Solid-angle density of [`Environment::sample`] in direction `dir`, with the
    /// choice probability `pmf`.
    pub fn pdf(&self, _dir: Vec3, pmf: f32) -> f32 {
        match self {
            Environment::Constant(_) => pmf / (4.0 * PI),
        }
    }
}
