//! Animation frames: a quad moving across the view over a 4-frame sequence. Each frame's
//! shutter is the interval the `[animation]` settings give, and the image's coverage
//! matches the analytic value of that interval, on both backends and both engines.

use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions};
use renderer::film::Film;
use renderer::render::{render_kind, EngineKind, RenderControl};
use renderer::scene::{load_scene_str, Scene};
use renderer::testing::ImageStats;
use std::path::Path;

/// Standard errors allowed between a frame's mean and its analytic coverage.
const Z_MAX: f64 = 4.5;

const FRAMES: u32 = 4;
const SHUTTER_ANGLE: f64 = 180.0;
/// The quad's half width; its centre moves from -START to +START over the sequence.
const HALF_WIDTH: f64 = 0.25;
const START: f64 = 1.5;

/// A pinhole camera at z = 1 looking at the z = 0 plane with a 90° field of view: the
/// view is x, y in [-1, 1]. An emitter 0.5 wide and 1 tall (radiance 1, nothing else in
/// the scene) slides along x; each camera sample sees 1 or 0.
fn scene() -> Scene {
    let toml = format!(
        r#"version = 1
[render]
resolution = [32, 32]
spp = 48
max_depth = 1
[camera]
look_from = [0, 0, 1]
look_at = [0, 0, 0]
fov = 90
[animation]
frames = {FRAMES}
fps = 24
shutter_angle = {SHUTTER_ANGLE}
[materials.black]
type = "diffuse"
reflectance = 0
[[shapes]]
type = "quad"
corners = [[-{h}, -0.5, 0], [{h}, -0.5, 0], [{h}, 0.5, 0], [-{h}, 0.5, 0]]
material = "black"
emission = [1, 1, 1]
motion = [{{ translate = [-{START}, 0, 0] }}, {{ translate = [{START}, 0, 0] }}]
"#,
        h = HALF_WIDTH
    );
    load_scene_str(&toml, Path::new("animation.toml")).unwrap()
}

/// The mean over the shutter `[t0, t1]` (sequence time) of the fraction of the view the
/// quad covers: its visible width |[c - h, c + h] ∩ [-1, 1]| (c = -S + 2·S·t) times its
/// height 1, over the view's area 4, integrated exactly (the width is piecewise linear
/// in c: integrated on a fine grid of its breakpoints' pieces by the trapezoid rule,
/// exact for piecewise-linear functions whose breakpoints lie on the grid).
fn analytic_coverage(t0: f64, t1: f64) -> f64 {
    let width = |c: f64| ((c + HALF_WIDTH).min(1.0) - (c - HALF_WIDTH).max(-1.0)).max(0.0);
    let (c0, c1) = (-START + 2.0 * START * t0, -START + 2.0 * START * t1);
    // Breakpoints of `width`: c = ±1 ± h.
    let mut cuts = vec![c0, c1];
    for b in [
        -1.0 - HALF_WIDTH,
        -1.0 + HALF_WIDTH,
        1.0 - HALF_WIDTH,
        1.0 + HALF_WIDTH,
    ] {
        if b > c0 && b < c1 {
            cuts.push(b);
        }
    }
    cuts.sort_by(f64::total_cmp);
    let integral: f64 = cuts
        .windows(2)
        .map(|w| 0.5 * (width(w[0]) + width(w[1])) * (w[1] - w[0]))
        .sum();
    integral / (c1 - c0) / 4.0
}

struct Frames<'a> {
    scene: &'a mut Scene,
    engine: EngineKind,
}

impl AccelTask for Frames<'_> {
    type Output = Vec<Film>;
    fn run<A: Accel>(self, accel: &A) -> Vec<Film> {
        // One build for every frame: only the camera's shutter changes between frames.
        (0..FRAMES)
            .map(|k| {
                self.scene.set_frame(k).unwrap();
                render_kind(self.scene, accel, self.engine, &RenderControl::default()).0
            })
            .collect()
    }
}

#[test]
fn frame_shutters_are_the_settings_intervals() {
    let mut scene = scene();
    assert_eq!(scene.frames(), FRAMES);
    for k in 0..FRAMES {
        scene.set_frame(k).unwrap();
        let open = k as f64 / FRAMES as f64;
        let close = (k as f64 + SHUTTER_ANGLE / 360.0) / FRAMES as f64;
        let (o, c) = scene.camera.shutter();
        assert_eq!((o, c), (open as f32, close as f32), "frame {k}");
        let (so, sc) = scene.animation.unwrap().shutter_seconds(k);
        assert!(
            (so - k as f64 / 24.0).abs() < 1e-12 && (sc - (k as f64 + 0.5) / 24.0).abs() < 1e-12
        );
    }
    assert!(scene.set_frame(FRAMES).is_err());
}

#[test]
fn moving_quad_coverage_per_frame_matches_the_analytic_value() {
    let mut scene = scene();
    for accel in [AccelKind::Embree, AccelKind::Bvh] {
        for engine in [EngineKind::Path, EngineKind::Wavefront] {
            let backend =
                Backend::build(accel, &scene.geometry, &BuildOptions::default(), 0).unwrap();
            let films = backend.run(Frames {
                scene: &mut scene,
                engine,
            });
            let mut means = Vec::new();
            for (k, film) in films.iter().enumerate() {
                let (t0, t1) = scene.animation.unwrap().shutter(k as u32);
                let want = analytic_coverage(t0 as f64, t1 as f64);
                let stats = ImageStats::of(film);
                // A frame with no coverage at all has no variance to scale by.
                let se = stats.standard_error().max(1e-4);
                let z = (stats.mean() - want) / se;
                assert!(
                    z.abs() < Z_MAX,
                    "{accel} {engine} frame {k}: coverage {} against {want} (z = {z:.2})",
                    stats.mean()
                );
                means.push(stats.mean());
            }
            // The frames differ: the quad enters, crosses and leaves.
            assert!(
                means[0] < 0.5 * means[1] && means[3] < means[2],
                "{means:?}"
            );
        }
    }
}
