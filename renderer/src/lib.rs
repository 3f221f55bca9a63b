//! Ember's renderer: everything above ray traversal, plus the safe Embree layer.
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod accel;
pub mod geometry;
pub mod math;
pub mod sampler;
pub mod sobol;
pub mod bsdf;
#[cfg(test)]
pub mod testing;
pub mod camera;
pub mod spawn;
pub mod light;
pub mod scene;
pub mod film;
pub mod integrator;
pub mod render;
