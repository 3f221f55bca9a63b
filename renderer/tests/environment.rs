//! Environment maps: known answers on both engines and both backends, and importance
//! sampling against uniform sampling.
//!
//! The known answer: a white (albedo 1) diffuse plane that fills the view reflects, at
//! every pixel, `L_o = (1/π) ∫_{H(n)} L(ω) (n·ω) dω`, the map's cosine-weighted integral
//! over the plane's hemisphere (nothing else is in the scene, so nothing blocks it, and a
//! flat surface sees itself nowhere). For a normal along an axis of the map's frame, the
//! hemisphere's boundary runs along pixel edges of a map whose width is a multiple of 4 and
//! whose height is even, so the integral of the piecewise-constant map is a finite sum
//! of closed-form per-pixel integrals, computed here from the lat-long formula of the
//! module header of `light/envmap.rs` (not from its code).

mod common;

use common::scene;
use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions};
use renderer::film::Film;
use renderer::light::EnvSampling;
use renderer::render::{render_kind, EngineKind, RenderControl, RenderStats};
use renderer::scene::{IntegratorKind, Scene};
use renderer::testing::ImageStats;
use std::f64::consts::PI;
use std::path::Path;

/// |z| above this fails (two-sided normal tail ≈ 6e-5 per test; ~60 z-tests here).
const Z_MAX: f64 = 4.5;

/// Map size: width a multiple of 4, height even (hemispheres of the axes on pixel edges).
const W: usize = 32;
const H: usize = 16;

/// A synthetic map: a colourful sky, darker ground with black pixels, and a one-pixel sun
/// of radiance `sun` (column 20, row 5: in the +x, +z quarter above the horizon).
fn pixel(x: usize, y: usize, sun: f32) -> [f32; 3] {
    if (x, y) == (20, 5) {
        return [sun, 0.8 * sun, 0.6 * sun];
    }
    let (u, v) = ((x as f32 + 0.5) / W as f32, (y as f32 + 0.5) / H as f32);
    if v < 0.5 {
        [
            0.2 + 0.6 * u,
            0.4 + 0.3 * (6.0 * u).sin().abs(),
            1.0 - 0.5 * v,
        ]
    } else if (x * 7 + y * 3).is_multiple_of(5) {
        [0.0; 3]
    } else {
        [0.3 * v, 0.2, 0.1 + 0.2 * u]
    }
}

fn write_map(dir: &Path, sun: f32) -> std::path::PathBuf {
    let path = dir.join(format!("sky-{sun}.exr"));
    exr::prelude::write_rgb_file(&path, W, H, |x, y| {
        let [r, g, b] = pixel(x, y, sun);
        (r, g, b)
    })
    .unwrap();
    path
}

/// `(1/π) ∫_{H(n)} L (n·ω) dω` of the channel average, `n` in the map's frame, along an
/// axis. In the map's frame `ω(θ, φ) = (sin θ sin φ, cos θ, −sin θ cos φ)`, `θ = π v`,
/// `φ = 2π u`, `dω = sin θ dθ dφ`; per pixel the integrand separates:
/// `∫∫ (n·ω) sin θ = n_x S₂ (cos φ₀ − cos φ₁) + n_y C Δφ − n_z S₂ (sin φ₁ − sin φ₀)`, with
/// `S₂ = ∫ sin²θ dθ` and `C = ∫ cos θ sin θ dθ`.
fn cosine_integral(n: [f64; 3], sun: f32) -> f64 {
    let mut sum = 0.0;
    for y in 0..H {
        let (t0, t1) = (PI * y as f64 / H as f64, PI * (y + 1) as f64 / H as f64);
        let s2 = (t1 / 2.0 - (2.0 * t1).sin() / 4.0) - (t0 / 2.0 - (2.0 * t0).sin() / 4.0);
        let c = (t1.sin().powi(2) - t0.sin().powi(2)) / 2.0;
        for x in 0..W {
            let (p0, p1) = (
                2.0 * PI * x as f64 / W as f64,
                2.0 * PI * (x + 1) as f64 / W as f64,
            );
            let integral = n[0] * s2 * (p0.cos() - p1.cos()) + n[1] * c * (p1 - p0)
                - n[2] * s2 * (p1.sin() - p0.sin());
            // The pixel is inside the hemisphere iff its centre is.
            let (tc, pc) = ((t0 + t1) / 2.0, (p0 + p1) / 2.0);
            let cos_c = n[0] * tc.sin() * pc.sin() + n[1] * tc.cos() - n[2] * tc.sin() * pc.cos();
            if cos_c > 0.0 {
                let [r, g, b] = pixel(x, y, sun);
                sum += (r + g + b) as f64 / 3.0 * integral;
            }
        }
    }
    sum / PI
}

/// A white plane filling the view, seen head on: `normal` is +y (a floor seen from above)
/// or +z (a wall seen from the front); `rotate` turns the map.
fn plane_scene(map: &Path, normal: char, rotate: f32, spp: u32) -> Scene {
    let (camera, corners) = match normal {
        'y' => (
            "look_from = [0, 1, 0]\nlook_at = [0, 0, 0]\nup = [0, 0, -1]",
            "[[-50, 0, 50], [50, 0, 50], [50, 0, -50], [-50, 0, -50]]",
        ),
        _ => (
            "look_from = [0, 0, 1]\nlook_at = [0, 0, 0]",
            "[[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]]",
        ),
    };
    scene(&format!(
        r#"
        version = 1
        [render]
        resolution = [12, 12]
        spp = {spp}
        max_depth = 4
        sampler = "independent"
        [camera]
        {camera}
        fov = 30
        [environment]
        map = "{}"
        rotate = {rotate}
        [materials.white]
        type = "diffuse"
        reflectance = 1.0
        [[shapes]]
        type = "quad"
        corners = {corners}
        material = "white"
        "#,
        map.display()
    ))
}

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

fn render(scene: &Scene, accel: AccelKind, engine: EngineKind) -> ImageStats {
    let backend = Backend::build(accel, &scene.geometry, &BuildOptions::default(), 0).unwrap();
    let (film, stats) = backend.run(KindTask { scene, engine });
    assert_eq!(stats.discarded, 0, "{accel} {engine}: discarded samples");
    ImageStats::of(&film)
}

/// Every pixel and the image mean equal the map's cosine-weighted integral over the
/// plane's hemisphere: a floor (+y), a wall (+z), and the wall under the map turned by
/// 90° (so that it faces the map's −x); every estimator, both engines, both backends.
#[test]
fn white_plane_under_a_map_reflects_its_cosine_weighted_integral() {
    let dir = tempfile::tempdir().unwrap();
    let map = write_map(dir.path(), 30.0);
    // (plane normal, map rotation, the world normal in the map's frame).
    let cases = [
        ('y', 0.0, [0.0, 1.0, 0.0]),
        ('z', 0.0, [0.0, 0.0, 1.0]),
        ('z', 90.0, [-1.0, 0.0, 0.0]),
    ];
    for (normal, rotate, n_map) in cases {
        let expected = cosine_integral(n_map, 30.0);
        let mut s = plane_scene(&map, normal, rotate, 32);
        for integrator in [
            IntegratorKind::Bsdf,
            IntegratorKind::Nee,
            IntegratorKind::Mis,
        ] {
            s.settings.integrator = integrator;
            for accel in AccelKind::ALL {
                for engine in EngineKind::ALL {
                    let what = format!(
                        "+{normal} plane, rotate {rotate}, {integrator:?}, {accel}, {engine}"
                    );
                    let st = render(&s, *accel, *engine);
                    let z = (st.mean() - expected) / st.standard_error();
                    assert!(
                        z.abs() < Z_MAX,
                        "{what}: mean {:.5} ± {:.5}, expected {expected:.5} (z = {z:.2})",
                        st.mean(),
                        st.standard_error()
                    );
                    // Every pixel too (144 pixels: a wider bound for the most extreme).
                    if integrator == IntegratorKind::Mis {
                        for (i, (m, v)) in st.pixel_mean.iter().zip(&st.pixel_var).enumerate() {
                            let z = (m - expected) / v.sqrt();
                            assert!(
                                z.abs() < Z_MAX + 1.0,
                                "{what}: pixel {i}: {m:.4} ± {:.4}, expected {expected:.4}",
                                v.sqrt()
                            );
                        }
                    }
                }
            }
        }
    }
}

/// Importance sampling beats uniform sampling on a map with a small bright sun: both are
/// unbiased, and at equal samples the pixel variance of importance sampling is lower
/// (next-event estimation only, where the light sampling strategy alone decides).
#[test]
fn importance_sampling_beats_uniform_sampling_on_a_sun() {
    let dir = tempfile::tempdir().unwrap();
    let map = write_map(dir.path(), 3000.0);
    let expected = cosine_integral([0.0, 1.0, 0.0], 3000.0);
    let mut s = plane_scene(&map, 'y', 0.0, 64);
    s.settings.integrator = IntegratorKind::Nee;
    let mut variance = Vec::new();
    for sampling in [EnvSampling::Importance, EnvSampling::Uniform] {
        s.lights.set_environment_sampling(sampling);
        let st = render(&s, AccelKind::Embree, EngineKind::Path);
        let z = (st.mean() - expected) / st.standard_error();
        assert!(
            z.abs() < Z_MAX,
            "{sampling}: mean {:.4} ± {:.4}, expected {expected:.4} (z = {z:.2})",
            st.mean(),
            st.standard_error()
        );
        variance.push(st.pixel_var.iter().sum::<f64>() / st.pixel_var.len() as f64);
    }
    eprintln!(
        "variance of the pixel mean: importance {:.3e}, uniform {:.3e} (ratio {:.1})",
        variance[0],
        variance[1],
        variance[1] / variance[0]
    );
    assert!(variance[0] < variance[1], "{variance:?}");
}

/// The map is seen directly and after a mirror bounce: a camera ray that escapes, and one
/// reflected by a perfect mirror, find the pixel of their direction.
#[test]
fn escaped_rays_see_the_map_directly_and_after_a_mirror() {
    let dir = tempfile::tempdir().unwrap();
    let map = write_map(dir.path(), 30.0);
    // Looking along +x, a little up and towards +z: u just above 1/4 (column 8), v just
    // below 1/2 (row 7, above the horizon); a narrow view inside that pixel.
    let direct = scene(&format!(
        r#"
        version = 1
        [render]
        resolution = [2, 2]
        spp = 4
        [camera]
        look_from = [0, 0, 0]
        look_at = [1, 0.05, 0.05]
        fov = 0.5
        [environment]
        map = "{}"
        "#,
        map.display()
    ));
    // A mirror facing +z at z = -1 seen from the origin looking along −z (a little up and
    // towards +x): the reflected rays go along +z, u just below 1/2 (column 15), row 7.
    let mirrored = scene(&format!(
        r#"
        version = 1
        [render]
        resolution = [2, 2]
        spp = 4
        [camera]
        look_from = [0, 0, 0]
        look_at = [0.05, 0.05, -1]
        fov = 0.5
        [environment]
        map = "{}"
        [materials.mirror]
        type = "mirror"
        reflectance = 1.0
        [[shapes]]
        type = "quad"
        corners = [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1]]
        material = "mirror"
        "#,
        map.display()
    ));
    for (s, column) in [(direct, 8), (mirrored, 15)] {
        let want = glam::Vec3::from(pixel(column, 7, 30.0));
        for accel in AccelKind::ALL {
            for engine in EngineKind::ALL {
                let backend =
                    Backend::build(*accel, &s.geometry, &BuildOptions::default(), 0).unwrap();
                let (film, _) = backend.run(KindTask {
                    scene: &s,
                    engine: *engine,
                });
                for p in film.mean() {
                    assert!(
                        (p - want).abs().max_element() < 1e-5,
                        "{accel} {engine}: column {column}: {p} instead of {want}"
                    );
                }
            }
        }
    }
}
