//! Helpers shared by the integration tests: build a scene from TOML text and render it on
//! Embree.
#![allow(dead_code)]

use renderer::accel::backend::{AccelKind, AccelTask};
use renderer::accel::embree::{Device, EmbreeAccel};
use renderer::accel::Accel;
use renderer::accel::BuildOptions;
use renderer::engine::Engine;
use renderer::film::Film;
use renderer::render::render_with;
use renderer::render::{render, RenderControl, RenderStats};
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

thread_local! {
    /// The backend [`render_scene`] and [`accel`] use on this thread (Embree unless inside
    /// [`on_each_backend`]).
    static BACKEND: std::cell::Cell<AccelKind> = const { std::cell::Cell::new(AccelKind::Embree) };
}

/// Runs `test` once per backend, [`render_scene`] and [`accel`] rendering and tracing on
/// it.
pub fn on_each_backend(test: impl Fn()) {
    for kind in AccelKind::ALL {
        BACKEND.set(*kind);
        eprintln!("on {kind:?}");
        test();
    }
    BACKEND.set(AccelKind::Embree);
}

/// The current backend ([`on_each_backend`]) built for `scene`.
pub fn accel(scene: &Scene) -> Box<dyn Accel> {
    match BACKEND.get() {
        AccelKind::Embree => Box::new(embree(scene)),
        AccelKind::Bvh => Box::new(renderer::accel::bvh::BvhAccel::build(&scene.geometry)),
    }
}

/// Renders on the current rayon pool, on the current backend ([`on_each_backend`]).
pub fn render_scene(scene: &Scene) -> (Film, RenderStats) {
    match BACKEND.get() {
        AccelKind::Embree => render(scene, &embree(scene), &RenderControl::default()),
        AccelKind::Bvh => render(
            scene,
            &renderer::accel::bvh::BvhAccel::build(&scene.geometry),
            &RenderControl::default(),
        ),
    }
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
