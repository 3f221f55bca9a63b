//! The renderer's integration tests, one module per suite, built as one test binary
//! (`cargo test -p renderer --test suite`; a suite: `--test suite engines::`). One binary
//! instantiates the generic render loops (the path engine per backend) once: as one
//! binary per suite, each re-instantiated them, the wavefront kernels then too (1137 s
//! of compile time for the 26 test binaries against 107 s for two: README, "Testing").
//! The wavefront kernels are now compiled in `renderer` itself.

mod common;

mod accel_diff;
mod animation;
mod camera_motion;
mod embree_layer;
mod embree_version;
mod engines;
mod environment;
mod estimators;
mod farm;
mod fuzz;
mod hard_cases;
mod instancing;
mod known_answers;
mod memory_estimate;
mod motion;
mod one_spawn_module;
mod reintersection;
mod scene_files;
mod texture_coordinates;
mod textures;
