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

use crate::common;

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

/// An icosphere of radius 1 at the origin: the icosahedron subdivided `levels` times,
/// vertices on the sphere, flat facets (no normals), outward windings.
fn icosphere(levels: u32) -> Vec<[[f64; 3]; 3]> {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let v = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let f = [
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let unit = |p: [f64; 3]| {
        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        [p[0] / l, p[1] / l, p[2] / l]
    };
    let mid = |a: [f64; 3], b: [f64; 3]| unit([a[0] + b[0], a[1] + b[1], a[2] + b[2]]);
    let mut tris: Vec<[[f64; 3]; 3]> = f
        .iter()
        .map(|&[a, b, c]| [unit(v[a]), unit(v[b]), unit(v[c])])
        .collect();
    for _ in 0..levels {
        tris = tris
            .iter()
            .flat_map(|&[a, b, c]| {
                let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
                [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
            })
            .collect();
    }
    tris
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `(1/π) ∫_{H(n)} L (n·ω) dω` of the channel average for any unit `n` in the map's
/// frame, by the midpoint rule on `s × s` cells per map pixel in (θ, φ) (the hemisphere's
/// edge cuts pixels anywhere here; [`cosine_integral`] is exact only for the axes).
fn cosine_integral_quadrature(n: [f64; 3], sun: f32, s: usize) -> f64 {
    let (dt, dp) = (PI / (H * s) as f64, 2.0 * PI / (W * s) as f64);
    let mut sum = 0.0;
    for y in 0..H * s {
        let t = (y as f64 + 0.5) * dt;
        let (st, ct) = t.sin_cos();
        let mut row = 0.0;
        for x in 0..W * s {
            let p = (x as f64 + 0.5) * dp;
            let (sp, cp) = p.sin_cos();
            let cos = n[0] * st * sp + n[1] * ct - n[2] * st * cp;
            if cos > 0.0 {
                let [r, g, b] = pixel(x / s, y / s, sun);
                row += (r + g + b) as f64 / 3.0 * cos;
            }
        }
        sum += row * st * dt * dp;
    }
    sum / PI
}

/// The furnace inside an environment map: a white (albedo 1) diffuse icosphere, flat
/// facets, under the synthetic map turned by 60°. A convex surface never sees itself, so
/// with every bounce allowed a point of normal `n` reflects exactly `E(n)/π`, the map's
/// cosine-weighted integral over `n`'s hemisphere (`cosine_integral_quadrature` at `n`
/// turned into the map's frame). The expected value of a pixel is the mean of that over the
/// pixel's area (the box filter: film positions are uniform in the pixel), computed here
/// by tracing 12 × 12 stratified camera rays per pixel against the same triangles (the
/// camera's own ray generation, a Möller–Trumbore test of our own); only pixels whose rays
/// all hit the sphere are tested (the silhouette's pixels also see the map directly).
/// The image mean over those pixels is z-tested on every estimator, engine and backend,
/// and every such pixel on MIS.
#[test]
fn white_sphere_under_a_map_reflects_the_cosine_integral_at_each_normal() {
    let dir = tempfile::tempdir().unwrap();
    let map = write_map(dir.path(), 30.0);
    let tris = icosphere(2);
    let mut obj = String::new();
    for (i, t) in tris.iter().enumerate() {
        for p in t {
            obj += &format!("v {} {} {}\n", p[0], p[1], p[2]);
        }
        obj += &format!("f {} {} {}\n", 3 * i + 1, 3 * i + 2, 3 * i + 3);
    }
    let obj_path = dir.path().join("icosphere.obj");
    std::fs::write(&obj_path, obj).unwrap();
    let rotate = 60.0f64;
    let mut s = scene(&format!(
        r#"
        version = 1
        [render]
        resolution = [16, 16]
        spp = 32
        max_depth = 4
        sampler = "independent"
        [camera]
        look_from = [0.6, 1.2, 2.6]
        look_at = [0, 0, 0]
        fov = 44
        [environment]
        map = "{}"
        rotate = {rotate}
        [materials.white]
        type = "diffuse"
        reflectance = 1.0
        [[shapes]]
        type = "mesh"
        file = "{}"
        material = "white"
        "#,
        map.display(),
        obj_path.display()
    ));
    // Each facet's reflected radiance: its normal turned into the map's frame,
    // d_map = R_y(−α) d_world.
    let (sa, ca) = rotate.to_radians().sin_cos();
    let facet_value: Vec<f64> = tris
        .iter()
        .map(|&[a, b, c]| {
            let n = cross(sub(b, a), sub(c, a));
            let l = dot(n, n).sqrt();
            let n = [n[0] / l, n[1] / l, n[2] / l];
            let n_map = [n[0] * ca - n[2] * sa, n[1], n[0] * sa + n[2] * ca];
            cosine_integral_quadrature(n_map, 30.0, 8)
        })
        .collect();
    // The quadrature against the exact integral at the axes.
    for axis in [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]] {
        let (q, e) = (
            cosine_integral_quadrature(axis, 30.0, 8),
            cosine_integral(axis, 30.0),
        );
        assert!(
            (q - e).abs() < 1e-3 * e,
            "quadrature {q} vs exact {e} at {axis:?}"
        );
    }
    // Expected pixel values (None: the pixel sees the map too).
    let (w, h) = s.camera.resolution();
    let k = 12;
    let expected: Vec<Option<f64>> = (0..w * h)
        .map(|i| {
            let (px, py) = (i % w, i / w);
            let mut sum = 0.0;
            for j in 0..k * k {
                let p = glam::Vec2::new(
                    px as f32 + ((j % k) as f32 + 0.5) / k as f32,
                    py as f32 + ((j / k) as f32 + 0.5) / k as f32,
                );
                let ray = s.camera.generate_ray(p, || glam::Vec2::ZERO, 0.5);
                let o = [ray.o.x as f64, ray.o.y as f64, ray.o.z as f64];
                let d = [ray.d.x as f64, ray.d.y as f64, ray.d.z as f64];
                let mut best: Option<(f64, usize)> = None;
                for (f, &[a, b, c]) in tris.iter().enumerate() {
                    let (e1, e2) = (sub(b, a), sub(c, a));
                    let pv = cross(d, e2);
                    let det = dot(e1, pv);
                    if det.abs() < 1e-14 {
                        continue;
                    }
                    let tv = sub(o, a);
                    let u = dot(tv, pv) / det;
                    let qv = cross(tv, e1);
                    let v = dot(d, qv) / det;
                    let t = dot(e2, qv) / det;
                    if u >= 0.0
                        && v >= 0.0
                        && u + v <= 1.0
                        && t > 0.0
                        && best.is_none_or(|b| t < b.0)
                    {
                        best = Some((t, f));
                    }
                }
                sum += facet_value[best?.1];
            }
            Some(sum / (k * k) as f64)
        })
        .collect();
    let inside: Vec<usize> = (0..expected.len())
        .filter(|&i| expected[i].is_some())
        .collect();
    assert!(
        inside.len() > 100,
        "{} pixels fully on the sphere",
        inside.len()
    );
    let want = inside.iter().map(|&i| expected[i].unwrap()).sum::<f64>() / inside.len() as f64;
    for integrator in [
        IntegratorKind::Bsdf,
        IntegratorKind::Nee,
        IntegratorKind::Mis,
    ] {
        s.settings.integrator = integrator;
        for accel in AccelKind::ALL {
            for engine in EngineKind::ALL {
                let what = format!("white sphere, {integrator:?}, {accel}, {engine}");
                let st = render(&s, *accel, *engine);
                let n = inside.len() as f64;
                let mean = inside.iter().map(|&i| st.pixel_mean[i]).sum::<f64>() / n;
                let se = inside.iter().map(|&i| st.pixel_var[i]).sum::<f64>().sqrt() / n;
                let z = (mean - want) / se;
                assert!(
                    z.abs() < Z_MAX,
                    "{what}: mean {mean:.5} ± {se:.5} over {} pixels, expected {want:.5} (z = {z:.2})",
                    inside.len()
                );
                if integrator == IntegratorKind::Mis {
                    for &i in &inside {
                        let (m, v, e) = (st.pixel_mean[i], st.pixel_var[i], expected[i].unwrap());
                        let z = (m - e) / v.sqrt();
                        assert!(
                            z.abs() < Z_MAX + 1.0,
                            "{what}: pixel {i}: {m:.4} ± {:.4}, expected {e:.4} (z = {z:.2})",
                            v.sqrt()
                        );
                    }
                }
            }
        }
    }
}
