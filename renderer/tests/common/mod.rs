//! Helpers shared by the integration tests: build a scene from TOML text and render it
//! with either engine on either backend.
#![allow(dead_code)]

pub use renderer::accel::backend::AccelKind;
use renderer::accel::backend::{AccelTask, Backend};
use renderer::accel::embree::{Device, EmbreeAccel};
use renderer::accel::Accel;
use renderer::accel::BuildOptions;
use renderer::engine::Engine;
use renderer::film::Film;
use renderer::render::render_with;
pub use renderer::render::EngineKind;
use renderer::render::{render, render_kind, RenderControl, RenderStats};
use renderer::scene::{load_scene, load_scene_str, Scene, SceneError};
use std::path::{Path, PathBuf};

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

/// Renders with the path engine on Embree, on the current rayon pool (for tests about
/// one configuration; the suites run the matrix through [`render_on`]).
pub fn render_scene(scene: &Scene) -> (Film, RenderStats) {
    let accel = embree(scene);
    render(scene, &accel, &RenderControl::default())
}

/// Renders with `engine` on `accel`, on the current rayon pool. The known-answer,
/// estimator, hard-case and motion suites take `engine` and `accel` as rstest
/// `#[values(...)]` parameters, so every case runs on every configuration.
pub fn render_on(scene: &Scene, engine: EngineKind, accel: AccelKind) -> (Film, RenderStats) {
    let backend = Backend::build(accel, &scene.geometry, &BuildOptions::default(), 0)
        .unwrap_or_else(|e| panic!("building {accel}: {e}"));
    backend.run(KindTask { scene, engine })
}

/// [`render_on`] on a pool of `threads` threads.
pub fn render_threads(
    scene: &Scene,
    engine: EngineKind,
    accel: AccelKind,
    threads: usize,
) -> (Film, RenderStats) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| render_on(scene, engine, accel))
}

/// Renders with `engine` on Embree and on the Rust BVH; asserts that no sample was
/// discarded.
pub fn render_both(scene: &Scene, engine: EngineKind) -> [Film; 2] {
    let (fe, se) = render_on(scene, engine, AccelKind::Embree);
    let (fb, sb) = render_on(scene, engine, AccelKind::Bvh);
    assert_eq!((se.discarded, sb.discarded), (0, 0), "non-finite samples");
    [fe, fb]
}

/// The fraction of pixels whose means agree within 1e-4 of the larger (at least 1e-3)
/// in every channel: for two renders with the same seeds whose hit points differ only in
/// their last bits, all but the pixels where a path grazed an edge and turned another way.
pub fn fraction_within_1e4(a: &Film, b: &Film) -> f64 {
    let (ma, mb) = (a.mean(), b.mean());
    let close = |x: &glam::Vec3, y: &glam::Vec3| {
        (*x - *y).abs().max_element() <= 1e-4 * x.max_element().max(y.max_element()).max(1e-3)
    };
    let near = ma.iter().zip(&mb).filter(|(x, y)| close(x, y)).count();
    near as f64 / ma.len() as f64
}

/// Renders with an engine chosen at run time on whichever backend it is run on.
struct KindTask<'a> {
    scene: &'a Scene,
    engine: EngineKind,
}

impl AccelTask for KindTask<'_> {
    type Output = (Film, RenderStats);
    fn run<A: Accel>(self, accel: &A) -> (Film, RenderStats) {
        render_kind(self.scene, accel, self.engine, &RenderControl::default())
    }
}

/// The repository's `scenes/` folder.
pub fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes")
}

/// Every file below `dir`.
pub fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// The mesh file a load error says is missing, if that is the error.
fn missing_mesh(e: &SceneError) -> Option<PathBuf> {
    match e {
        SceneError::Invalid { message, .. } => {
            let (_, rest) = message.split_once("not found (looked for ")?;
            Some(PathBuf::from(rest.strip_suffix(')')?))
        }
        _ => None,
    }
}

/// Every shipped scene (`scenes/**/*.toml`), loaded, in path order. A benchmark scene
/// (`scenes/shared/`) is skipped when a mesh it names is absent (those live in ../shared,
/// or are generated); any other load error fails the test.
pub fn shipped_scenes() -> Vec<(PathBuf, Scene)> {
    let mut files: Vec<PathBuf> = walk(&scenes_dir())
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    let mut scenes = Vec::new();
    for file in files {
        match load_scene(&file) {
            Ok(s) => scenes.push((file, s)),
            Err(e) => match missing_mesh(&e) {
                Some(mesh)
                    if file.parent().is_some_and(|p| p.ends_with("shared")) && !mesh.exists() =>
                {
                    eprintln!("skipped {}: {e}", file.display());
                }
                _ => panic!("{}: {e}", file.display()),
            },
        }
    }
    scenes
}

/// Renders `scene` with `engine` on whichever backend [`AccelTask`] is run on.
pub struct RenderTask<'a, E> {
    /// The scene.
    pub scene: &'a Scene,
    /// The engine.
    pub engine: &'a E,
}

impl<E: Engine> AccelTask for RenderTask<'_, E> {
    type Output = (Film, RenderStats);
    fn run<A: Accel>(self, accel: &A) -> (Film, RenderStats) {
        render_with(self.scene, accel, self.engine, &RenderControl::default())
    }
}
