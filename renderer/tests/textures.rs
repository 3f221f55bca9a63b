//! Known answers for image textures and alpha cut-outs, on both backends and in both
//! engines: z-tests with the standard error measured from the render (independent sampler).

use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions};
use renderer::engine::Engine;
use renderer::film::Film;
use renderer::integrator::{PathEngine, WavefrontEngine};
use renderer::render::{render_with, RenderControl, RenderStats};
use renderer::scene::{load_scene, IntegratorKind, Scene};
use renderer::testing::ImageStats;
use std::path::Path;

/// |z| above this fails: 36 z-tests here, so a correct renderer fails one by chance with
/// probability ≈ 36·6e-5 ≈ 2e-3 (two-sided normal tail at 4).
const Z_MAX: f64 = 4.0;

const INTEGRATORS: [IntegratorKind; 3] = [
    IntegratorKind::Bsdf,
    IntegratorKind::Nee,
    IntegratorKind::Mis,
];

struct Task<'a, E> {
    scene: &'a Scene,
    engine: &'a E,
}

impl<E: Engine> AccelTask for Task<'_, E> {
    type Output = (Film, RenderStats);
    fn run<A: Accel>(self, accel: &A) -> (Film, RenderStats) {
        render_with(self.scene, accel, self.engine, &RenderControl::default())
    }
}

/// Renders `scene` with every integrator, both engines and both backends; checks each
/// image's mean against `expected`.
fn assert_every_render(scene: &mut Scene, expected: f64, what: &str) {
    for kind in AccelKind::ALL {
        let backend =
            Backend::build(*kind, &scene.geometry, &BuildOptions::default(), 0).expect("backend");
        for integrator in INTEGRATORS {
            scene.settings.integrator = integrator;
            let path = backend.run(Task {
                scene,
                engine: &PathEngine,
            });
            let wavefront = backend.run(Task {
                scene,
                engine: &WavefrontEngine {
                    batch: 256,
                    ..Default::default()
                },
            });
            for (engine, (film, stats)) in [("path", path), ("wavefront", wavefront)] {
                assert_eq!(stats.discarded, 0, "{what}: discarded samples");
                let s = ImageStats::of(&film);
                let z = (s.mean() - expected) / s.standard_error().max(1e-12);
                assert!(
                    z.abs() < Z_MAX,
                    "{what} ({kind}, {integrator:?}, {engine} engine): mean {:.5} ± {:.5}, expected {expected:.5} (z = {z:.2})",
                    s.mean(),
                    s.standard_error()
                );
            }
        }
    }
}

/// A square in the plane y = `y`, half-side `half`, facing +y, with texture coordinates
/// equal to the world x and −z (so a texture of period 1 in uv repeats every unit).
fn square_obj(path: &Path, y: f32, half: f32) {
    square_obj_scaled(path, y, half, 1.0);
}

/// [`square_obj`] with texture coordinates `k` times the world x and −z (a texture of
/// period 1 in uv repeats `k` times per unit).
fn square_obj_scaled(path: &Path, y: f32, half: f32, k: f32) {
    let h = half;
    let t = half * k;
    let text = format!(
        "v {} {y} {h}\nv {h} {y} {h}\nv {h} {y} {}\nv {} {y} {}\n\
         vt {} {}\nvt {t} {}\nvt {t} {t}\nvt {} {t}\nf 1/1 2/2 3/3 4/4\n",
        -h, -h, -h, -h, -t, -t, -t, -t
    );
    std::fs::write(path, text).unwrap();
}

/// A 2×2 checkerboard PNG: texels `a` at (0,0) and (1,1), `b` elsewhere.
fn checker_png(path: &Path, a: [u8; 3], b: [u8; 3]) {
    let img = image::RgbImage::from_fn(2, 2, |x, y| {
        image::Rgb(if (x + y) % 2 == 0 { a } else { b })
    });
    img.save(path).unwrap();
}

/// sRGB to linear (IEC 61966-2-1).
fn linear(c: u8) -> f64 {
    let c = c as f64 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// The camera at height `h` looking straight down at the origin, with a square field that
/// spans x, z ∈ [−½, ½] on the plane y = 0 (one period of the textures): a plane parallel
/// to the image maps to it affinely, so pixel samples fall uniformly over the period.
fn camera_over_a_period(h: f64) -> String {
    let fov = 2.0 * (0.5 / h).atan().to_degrees();
    format!(
        "[camera]\nlook_from = [0, {h}, 0]\nlook_at = [0, 0, 0]\nup = [0, 0, -1]\nfov = {fov}\n"
    )
}

/// The diffuse `floor.obj` in `dir` textured with `texture` (its reflectance), under a
/// uniform sky of radiance `l`, seen by `camera_over_a_period(2.0)`, 24×24 at 16 spp,
/// with `texture_filter = filter` when given.
fn checker_floor_scene(dir: &Path, texture: &str, filter: Option<&str>, l: f64) -> Scene {
    let file = dir.join(format!("{texture}-{}.toml", filter.unwrap_or("default")));
    let filter = filter.map_or(String::new(), |f| format!("texture_filter = \"{f}\""));
    std::fs::write(
        &file,
        format!(
            r#"
            version = 1
            [render]
            resolution = [24, 24]
            spp = 16
            max_depth = 4
            sampler = "independent"
            {filter}
            {}
            [environment]
            radiance = [{l}, {l}, {l}]
            [materials.checker]
            type = "diffuse"
            reflectance = {{ texture = "{texture}" }}
            [[shapes]]
            type = "mesh"
            file = "floor.obj"
            material = "checker"
            "#,
            camera_over_a_period(2.0)
        ),
    )
    .unwrap();
    load_scene(&file).unwrap_or_else(|e| panic!("{e}"))
}

/// A diffuse plane with a checkerboard reflectance (sRGB colours) under a uniform sky of
/// radiance L: each point reflects ρ(uv)·L, so the image mean over a whole period is the
/// mean albedo (of the linear, decoded texels) × L, whatever the filtering.
#[test]
fn checkerboard_albedo_under_a_uniform_sky_averages_to_the_mean_albedo() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = ([230, 120, 40], [30, 200, 90]);
    checker_png(&dir.path().join("checker.png"), a, b);
    square_obj(&dir.path().join("floor.obj"), 0.0, 4.0);
    let l = 0.8;
    let mut scene = checker_floor_scene(dir.path(), "checker.png", None, l);
    let mean_albedo: f64 = (0..3)
        .map(|c| (linear(a[c]) + linear(b[c])) / 2.0)
        .sum::<f64>()
        / 3.0;
    assert_every_render(&mut scene, mean_albedo * l, "checkerboard albedo");
}

/// MIP-mapping keeps the mean: a diffuse plane with an 8×8 texture of 2×2-texel checker
/// cells (16-bit sRGB, so the levels hold the linear means unquantised) repeated 8 times
/// across the view, 24 pixels wide: a pixel covers about 2.7 texels, so the ray cones read
/// between level 1 (a checker of single texels) and level 2 (all texels the mean colour),
/// at level ≈ 1.4. The image mean is the mean albedo × L as with bilinear lookups, on
/// every engine, backend and estimator; and the levels are used: the per-pixel variance
/// (BSDF sampling, where the sky adds none) falls well below the bilinear image's.
#[test]
fn mip_mapped_checkerboard_keeps_the_mean_albedo() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = ([60000u16, 30000, 9000], [7000u16, 50000, 20000]);
    let img = image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_fn(8, 8, |x, y| {
        image::Rgb(if (x / 2 + y / 2) % 2 == 0 { a } else { b })
    });
    img.save(dir.path().join("checker16.png")).unwrap();
    square_obj_scaled(&dir.path().join("floor.obj"), 0.0, 4.0, 8.0);
    let l = 0.8;
    let file = |filter: &str| checker_floor_scene(dir.path(), "checker16.png", Some(filter), l);
    let lin16 = |c: u16| {
        let c = c as f64 / 65535.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    let mean_albedo: f64 = (0..3)
        .map(|c| (lin16(a[c]) + lin16(b[c])) / 2.0)
        .sum::<f64>()
        / 3.0;
    let mut mip = file("mip");
    let mut bilinear = file("bilinear");
    assert!(mip.info.texture_bytes > bilinear.info.texture_bytes);
    assert_every_render(&mut mip, mean_albedo * l, "MIP-mapped checkerboard");
    // The levels are read, by both engines: the pixels' variance drops.
    let pixel_variance = |scene: &mut Scene, wavefront: bool| {
        scene.settings.integrator = IntegratorKind::Bsdf;
        let backend = Backend::build(
            AccelKind::ALL[0],
            &scene.geometry,
            &BuildOptions::default(),
            0,
        )
        .expect("backend");
        let (film, _) = if wavefront {
            backend.run(Task {
                scene,
                engine: &WavefrontEngine {
                    batch: 256,
                    ..Default::default()
                },
            })
        } else {
            backend.run(Task {
                scene,
                engine: &PathEngine,
            })
        };
        film.variance_of_mean()
            .iter()
            .map(|v| v.to_array().iter().map(|&x| x as f64).sum::<f64>())
            .sum::<f64>()
    };
    for wavefront in [false, true] {
        let vm = pixel_variance(&mut mip, wavefront);
        let vb = pixel_variance(&mut bilinear, wavefront);
        eprintln!("pixel variance (wavefront: {wavefront}): MIP {vm:.3e}, bilinear {vb:.3e}");
        assert!(
            vm < 0.5 * vb,
            "MIP-mapping should smooth the pixels (wavefront: {wavefront}): variance {vm:.3e} vs bilinear {vb:.3e}"
        );
    }
}

/// A floor (albedo ρ) under a uniform sky (radiance L), seen through nothing, lit through
/// a black screen above it whose alpha is a checkerboard of holes and solid cells: every
/// direction from the floor to the sky crosses the screen at a point that moves with the
/// floor point by a translation, so over a whole period of floor points it is clear half
/// the time, and the image mean is ρ·L/2 (the screen, 1000 units wide at height 1, hides
/// all but 1e-6 of the sky's cosine-weighted solid angle). Through NEE (shadow rays) and
/// BSDF sampling (closest hits) alike.
#[test]
fn a_half_transparent_checkerboard_screen_halves_the_floor_irradiance() {
    let dir = tempfile::tempdir().unwrap();
    let img = image::GrayImage::from_fn(2, 2, |x, y| {
        image::Luma([if (x + y) % 2 == 0 { 255 } else { 0 }])
    });
    img.save(dir.path().join("holes.png")).unwrap();
    square_obj(&dir.path().join("floor.obj"), 0.0, 4.0);
    square_obj(&dir.path().join("screen.obj"), 1.0, 1000.0);
    let (rho, l) = (0.5, 1.0);
    let file = dir.path().join("scene.toml");
    std::fs::write(
        &file,
        format!(
            r#"
            version = 1
            [render]
            resolution = [24, 24]
            spp = 32
            max_depth = 4
            sampler = "independent"
            {}
            [environment]
            radiance = [{l}, {l}, {l}]
            [materials.floor]
            type = "diffuse"
            reflectance = {rho}
            [materials.screen]
            type = "diffuse"
            reflectance = 0
            alpha = {{ texture = "holes.png" }}
            [[shapes]]
            type = "mesh"
            file = "floor.obj"
            material = "floor"
            [[shapes]]
            type = "mesh"
            file = "screen.obj"
            material = "screen"
            "#,
            camera_over_a_period(0.5)
        ),
    )
    .unwrap();
    let mut scene = load_scene(&file).unwrap_or_else(|e| panic!("{e}"));
    assert!(scene.info.features.iter().any(|f| f == "alpha cut-outs"));
    assert_every_render(&mut scene, rho * l / 2.0, "alpha screen");
}
