//! The wavefront engine against the path engine: the same estimator and the same random
//! numbers per (pixel, sample, dimension), so the same image. On the Rust BVH, whose batch
//! queries are its single queries, the films must be identical bit for bit; on Embree,
//! whose 16-ray packets may take other kernels than single rays on some ISAs, they must be
//! identical or agree within the statistical tolerance.

mod common;

use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions};
use renderer::engine::Engine;
use renderer::film::Film;
use renderer::integrator::{PathEngine, WavefrontEngine};
use renderer::render::{render_with, RenderControl, RenderStats};
use renderer::scene::{load_scene, Scene, SceneError};
use renderer::testing::ImageStats;
use std::path::{Path, PathBuf};

struct Render<'a, E> {
    scene: &'a Scene,
    engine: &'a E,
}

impl<E: Engine> AccelTask for Render<'_, E> {
    type Output = (Film, RenderStats);
    fn run<A: Accel>(self, accel: &A) -> (Film, RenderStats) {
        render_with(self.scene, accel, self.engine, &RenderControl::default())
    }
}

fn render<E: Engine>(scene: &Scene, backend: &Backend, engine: &E) -> (Film, RenderStats) {
    backend.run(Render { scene, engine })
}

fn same_film(a: &Film, b: &Film) -> bool {
    a == b
}

fn scene_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            scene_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(p);
        }
    }
}

/// Every shipped scene whose meshes are present (benchmark scenes read theirs from
/// `../shared`, and one needs a generated PLY), at a small size.
fn shipped_scenes() -> Vec<(PathBuf, Scene)> {
    let mut files = Vec::new();
    scene_files(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes"),
        &mut files,
    );
    files.sort();
    let mut scenes = Vec::new();
    for f in files {
        match load_scene(&f) {
            Ok(mut s) => {
                s.set_resolution(24, 24);
                s.settings.spp = 4;
                scenes.push((f, s));
            }
            // A mesh file that is not there: the scene is skipped, as the README says.
            Err(e @ SceneError::Invalid { .. }) if e.to_string().contains("not found") => {}
            Err(e) => panic!("{}: {e}", f.display()),
        }
    }
    assert!(scenes.len() >= 12, "only {} scenes loaded", scenes.len());
    scenes
}

#[test]
fn wavefront_engine_matches_the_path_engine_on_every_shipped_scene() {
    let wavefront = WavefrontEngine { batch: 256 };
    for (file, scene) in shipped_scenes() {
        for kind in AccelKind::ALL {
            let backend = Backend::build(*kind, &scene.geometry, &BuildOptions::default(), 0)
                .expect("backend");
            let (a, sa) = render(&scene, &backend, &PathEngine);
            let (b, sb) = render(&scene, &backend, &wavefront);
            assert_eq!(sa.discarded, sb.discarded, "{}", file.display());
            if same_film(&a, &b) {
                continue;
            }
            assert_eq!(
                *kind,
                AccelKind::Embree,
                "{}: the Rust BVH's batches are its single queries, yet the images differ",
                file.display()
            );
            let z = ImageStats::of(&b).z_against(&ImageStats::of(&a));
            assert!(z.abs() < 4.0, "{} on Embree: z = {z:.2}", file.display());
        }
    }
}

#[test]
fn wavefront_engine_is_the_same_for_any_thread_count_and_batch_size() {
    let mut scene = common::scene(
        r#"
        version = 1
        [render]
        resolution = [40, 30]
        spp = 6
        max_depth = 12
        [camera]
        look_from = [0, 1, 6.8]
        look_at = [0, 1, 0]
        fov = 19.5
        [[shapes]]
        type = "mesh"
        file = "cornell-box/CornellBox-Sphere.obj"
        "#,
    );
    scene.settings.roulette_depth = 2;
    let backend = Backend::build(
        AccelKind::Embree,
        &scene.geometry,
        &BuildOptions::default(),
        0,
    )
    .unwrap();
    let reference = {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        pool.install(|| render(&scene, &backend, &WavefrontEngine::default()).0)
    };
    // Batches of 1 and 7 paths end in the middle of pixels and leave lanes that end early
    // beside lanes that go on: compaction must not change any path.
    for (threads, batch) in [(2, 1024), (3, 1024), (2, 1), (2, 7)] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let film = pool.install(|| render(&scene, &backend, &WavefrontEngine { batch }).0);
        assert!(
            same_film(&film, &reference),
            "{threads} threads, batch {batch}: the image differs"
        );
    }
}
