//! Ember's renderer: everything above ray traversal, plus the safe Embree layer.
#![deny(unsafe_code)]
#![warn(missing_docs)]
// `!(x > 0.0)` is how this crate rejects NaN along with the out-of-range values; clippy's
// suggested `partial_cmp` spelling hides that intent.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

/// Compiles each wrapped function once per kernel instruction set with
/// [`multiversion`]: AVX-512 (F, BW, CD, DQ, VL), AVX2 + FMA, and baseline, the widest the
/// CPU has chosen at run time. One list for every such function, so that the wavefront
/// kernels and the traversal they call run in the same set, which
/// [`integrator::kernel_isa`] names.
macro_rules! per_kernel_isa {
    ($($item:item)*) => {
        $(
            #[multiversion::multiversion(targets(
                "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma+bmi1+bmi2+lzcnt+popcnt",
                "x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
            ))]
            $item
        )*
    };
}

/// Whether `isa`, a version's target (`multiversion::target::selected_target!()` inside a
/// function compiled through [`per_kernel_isa!`]), has the x86 feature `feature`: false
/// on other architectures, which do not know x86 feature names (`supports_feature_str`
/// panics on them).
pub(crate) fn x86_isa_has(isa: &multiversion::target::Target, feature: &str) -> bool {
    cfg!(target_arch = "x86_64") && isa.supports_feature_str(feature)
}

pub mod accel;
pub mod alpha;
pub mod bench;
pub mod bsdf;
pub mod camera;
pub mod engine;
pub mod farm;
pub mod film;
pub mod geometry;
pub mod integrator;
pub mod interaction;
pub mod light;
pub mod material;
pub mod math;
pub mod memory;
pub mod metrics;
pub mod motion;
pub mod multijitter;
mod names;
pub mod ray_order;
pub mod render;
pub mod sample_dims;
pub mod sampler;
pub mod scene;
pub mod sobol;
pub mod spawn;
/// Statistical test support (chi-square harness, image z-tests): for tests and
/// benchmarks only, behind the `testing` feature.
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod texture;
pub mod triangle;
