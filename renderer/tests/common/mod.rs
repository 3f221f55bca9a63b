//! Helpers shared by the integration tests: build a scene from TOML text and render it on
//! Embree.
#![allow(dead_code)]

use renderer::accel::embree::{Device, EmbreeAccel};
use renderer::accel::BuildOptions;
use renderer::film::Film;
use renderer::render::{render, RenderControl, RenderStats};
use renderer::scene::{load_scene_str, Scene};
use std::path::Path;

/// Loads a scene from TOML text (relative files resolve against `scenes/`).
pub fn scene(toml: &str) -> Scene {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/test.toml");
    load_scene_str(toml, &base).unwrap_or_else(|e| panic!("test scene: {e}"))
}

/// Builds Embree for `scene`.
pub fn embree(scene: &Scene) -> EmbreeAccel {
    let device = Device::new("").expect("Embree device");
    EmbreeAccel::build(&device, &scene.geometry, &BuildOptions::default()).expect("Embree build")
}

/// Renders on the current rayon pool.
pub fn render_scene(scene: &Scene) -> (Film, RenderStats) {
    let accel = embree(scene);
    render(scene, &accel, &RenderControl::default())
}

/// Renders on Embree and on the Rust BVH; asserts that no sample was discarded.
pub fn render_both(scene: &Scene) -> [Film; 2] {
    let e = embree(scene);
    let b = renderer::accel::bvh::BvhAccel::build(&scene.geometry);
    let (fe, se) = render(scene, &e, &RenderControl::default());
    let (fb, sb) = render(scene, &b, &RenderControl::default());
    assert_eq!((se.discarded, sb.discarded), (0, 0), "non-finite samples");
    [fe, fb]
}

/// Renders on a pool of `threads` threads.
pub fn render_threads(scene: &Scene, threads: usize) -> (Film, RenderStats) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let accel = embree(scene);
    pool.install(|| render(scene, &accel, &RenderControl::default()))
}
