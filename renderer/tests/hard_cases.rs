//! Numerical stability on hard cases, each with a known or differential answer, on both
//! backends. Every render here must also discard no sample (no NaN, Inf or negative value
//! reaches the film), except the negative control at the end, which plants a NaN to show
//! that the discard count does fire.

use crate::common;

use common::{AccelKind, EngineKind};
use rstest::rstest;

use renderer::film::Film;
use renderer::material::{DiffuseMaterial, Material, Param};
use renderer::math::Rgb;
use renderer::scene::{load_scene_str, IntegratorKind, Scene, BUILTIN_CORNELL_BOX};
use renderer::testing::{square_light_irradiance, square_light_scene, ImageStats};
use std::path::Path;
use std::time::{Duration, Instant};

const Z_MAX: f64 = 4.5;

fn scene(text: &str) -> Scene {
    load_scene_str(text, Path::new("hard-case.toml")).unwrap_or_else(|e| panic!("{e}"))
}

fn both(s: &Scene, engine: EngineKind) -> [Film; 2] {
    common::render_both(s, engine)
}

fn assert_mean(f: &Film, expected: f64, what: &str) {
    let s = ImageStats::of(f);
    // Nearly noiseless estimators (a tiny light seen by NEE) are limited by f32 rounding
    // of the radiance (≈1e-7 per operation, over ~100 operations): a floor of 1e-5
    // relative on the standard error.
    let se = s.standard_error().max(1e-5 * expected.abs()).max(1e-12);
    let z = (s.mean() - expected) / se;
    assert!(
        z.abs() < Z_MAX,
        "{what}: {} ± {}, expected {expected} (z {z:.2})",
        s.mean(),
        s.standard_error()
    );
}

/// The Cornell box scaled by `scale` and moved by `offset` (every shape and the camera).
fn cornell_at(scale: f64, offset: f64) -> Scene {
    let mut text = BUILTIN_CORNELL_BOX.replace(
        "type = \"quad\"",
        &format!("type = \"quad\"\ntransform = {{ scale = {scale}, translate = [{offset}, {offset}, {offset}] }}"),
    );
    let p = |x: f64, y: f64, z: f64| {
        format!(
            "[{}, {}, {}]",
            x * scale + offset,
            y * scale + offset,
            z * scale + offset
        )
    };
    text = text.replace(
        "look_from = [0, 1, 3.9]",
        &format!("look_from = {}", p(0.0, 1.0, 3.9)),
    );
    text = text.replace(
        "look_at = [0, 1, 0]",
        &format!("look_at = {}", p(0.0, 1.0, 0.0)),
    );
    let mut s = scene(&text);
    s.set_resolution(24, 24);
    s.settings.spp = 64;
    s.settings.sampler = renderer::sampler::SamplerKind::Independent;
    s
}

/// Relative difference allowed between two pixels whose samples trace the same paths (same
/// seed, a scene only scaled): the paths' arithmetic differs by f32 rounding alone, a few
/// hundred operations of relative error ≤ 6e-8 each (measured: at most 5e-6, both backends,
/// Embree 3 and 4). One of a pixel's 64 samples taking another path would move it by about
/// 1e-2, a hundred times more.
const SAME_PATHS_REL: f64 = 1e-4;

/// Standard errors allowed per pixel when paths differ: two-sided 5.7e-7 per pixel, so under
/// 1e-3 over the 1 152 pixels compared. The variance of a difference is bounded by the sum
/// of the two variances, since the shared seed correlates the two renders positively.
const Z_PIXEL: f64 = 5.0;

#[rstest]
fn cornell_box_at_every_scale_and_far_from_the_origin(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
) {
    let reference = ImageStats::of(&both(&cornell_at(1.0, 0.0), engine)[0]);
    for (scale, offset) in [(1e-4, 0.0), (1e5, 0.0), (1.0, 1e5)] {
        for (i, f) in both(&cornell_at(scale, offset), engine).iter().enumerate() {
            let st = ImageStats::of(f);
            let what = format!("scale {scale} offset {offset} backend {i}");
            let z = st.z_against(&reference);
            assert!(z.abs() < Z_MAX, "{what}: image mean z {z:.2}");
            // Pixel by pixel: both renders use seed 0, so pixel p's samples draw the same
            // numbers in both.
            for (p, (m, r)) in st.pixel_mean.iter().zip(&reference.pixel_mean).enumerate() {
                let d = m - r;
                if offset == 0.0 {
                    // Scaling alone: the same paths, so equal up to rounding.
                    assert!(
                        d.abs() <= SAME_PATHS_REL * r.abs().max(1e-6),
                        "{what}: pixel {p} is {m}, {r} at scale 1 (relative {:.1e})",
                        d.abs() / r.abs()
                    );
                } else {
                    // Far from the origin, positions are rounded to 1/128 of a unit (a box
                    // of 2 units): paths diverge, and the pixels agree within their noise.
                    let se = (st.pixel_var[p] + reference.pixel_var[p]).sqrt();
                    let se = se.max(SAME_PATHS_REL * r.abs()).max(1e-12);
                    assert!(
                        d.abs() < Z_PIXEL * se,
                        "{what}: pixel {p} is {m}, {r} at the origin (z {:.2})",
                        d / se
                    );
                }
            }
        }
    }
}

/// A white plane under a white sky is a furnace: every pixel is 1, however grazing the
/// view (self-shadowing would darken it).
#[rstest]
fn grazing_views_of_a_furnace_plane(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
) {
    for angle in [60.0f64, 85.0, 89.0, 89.9] {
        let elev = (90.0 - angle).to_radians();
        let (h, d) = (elev.sin(), elev.cos());
        let s = scene(&format!(
            r#"
            version = 1
            [render]
            resolution = [16, 8]
            spp = 32
            max_depth = 16
            sampler = "independent"
            [camera]
            look_from = [0, {h}, {d}]
            look_at = [0, 0, 0]
            fov = 0.5
            [environment]
            radiance = [1, 1, 1]
            [materials.white]
            type = "diffuse"
            reflectance = 1
            [[shapes]]
            type = "quad"
            corners = [[-1e4, 0, 1e4], [1e4, 0, 1e4], [1e4, 0, -1e4], [-1e4, 0, -1e4]]
            material = "white"
            "#
        ));
        for f in both(&s, engine) {
            assert_mean(&f, 1.0, &format!("plane at {angle}°"));
        }
    }
}

/// Inside a closed unlit sphere (coarse, with interpolated normals that disagree with the
/// facets) under a bright sky, nothing leaks in: the image is exactly black.
#[rstest]
fn closed_unlit_mesh_with_shading_normals_leaks_nothing(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
) {
    for flip in [false, true] {
        let s = scene(&format!(
            r#"
            version = 1
            [render]
            resolution = [16, 16]
            spp = 16
            [camera]
            look_from = [0.3, -0.2, 0.1]
            look_at = [1, 0, 0]
            fov = 120
            [environment]
            radiance = [5, 5, 5]
            [materials.glossy]
            type = "glossy"
            diffuse = 0.5
            specular = 0.3
            roughness = 0.3
            [[shapes]]
            type = "sphere"
            center = [0, 0, 0]
            radius = 1
            subdivisions = 1
            material = "glossy"
            flip_normals = {flip}
            "#
        ));
        for (i, f) in both(&s, engine).iter().enumerate() {
            let lit = f.mean().iter().filter(|p| **p != glam::Vec3::ZERO).count();
            assert_eq!(
                lit, 0,
                "light leaked into {lit} pixels (flip {flip}, backend {i})"
            );
        }
    }
}

/// The closed unlit sphere again, with a normal map (and, separately, a bump map) whose
/// normals tilt up to nearly 90° in random directions, texel by texel: a map's normal
/// behind the geometric normal is refused and directions are still checked against the
/// geometric side, so nothing leaks in either: the image is exactly black.
#[rstest]
fn closed_unlit_mesh_with_normal_and_bump_maps_leaks_nothing(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
) {
    let dir = tempfile::tempdir().unwrap();
    let mut state = 12345u32;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        (state >> 24) as u8
    };
    // Tangent-space normals with z ≥ 0 (blue ≥ 128) but x, y anywhere: grazing tilts.
    let normals = image::RgbImage::from_fn(16, 16, |_, _| {
        image::Rgb([next(), next(), 128 + next() / 8])
    });
    normals.save(dir.path().join("normals.png")).unwrap();
    let heights = image::GrayImage::from_fn(16, 16, |_, _| image::Luma([next()]));
    heights.save(dir.path().join("heights.png")).unwrap();
    for map in [
        r#"normal_map = { texture = "normals.png" }"#,
        r#"bump_map = { texture = "heights.png", scale = 0.5 }"#,
    ] {
        for flip in [false, true] {
            let file = dir.path().join("sphere.toml");
            std::fs::write(
                &file,
                format!(
                    r#"
                    version = 1
                    [render]
                    resolution = [16, 16]
                    spp = 16
                    [camera]
                    look_from = [0.3, -0.2, 0.1]
                    look_at = [1, 0, 0]
                    fov = 120
                    [environment]
                    radiance = [5, 5, 5]
                    [materials.glossy]
                    type = "glossy"
                    diffuse = 0.5
                    specular = 0.3
                    roughness = 0.3
                    {map}
                    [[shapes]]
                    type = "sphere"
                    center = [0, 0, 0]
                    radius = 1
                    subdivisions = 1
                    material = "glossy"
                    flip_normals = {flip}
                    "#
                ),
            )
            .unwrap();
            let s = renderer::scene::load_scene(&file).unwrap_or_else(|e| panic!("{e}"));
            for (i, f) in both(&s, engine).iter().enumerate() {
                let lit = f.mean().iter().filter(|p| **p != glam::Vec3::ZERO).count();
                assert_eq!(
                    lit, 0,
                    "light leaked into {lit} pixels ({map}, flip {flip}, backend {i})"
                );
            }
        }
    }
}

/// Between two parallel emitting mirrors of reflectance r, a ray bounces forever; with
/// Russian roulette the render terminates and converges to Le·(1 + r + r² + …) = Le/(1-r).
/// With r = 1 (no loss at all) it still terminates in bounded time.
#[rstest]
fn facing_mirrors_terminate_with_the_geometric_series(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
) {
    let text = |r: f64| {
        format!(
            r#"
            version = 1
            [render]
            resolution = [8, 8]
            spp = 256
            max_depth = 100000
            sampler = "independent"
            [camera]
            look_from = [0, 0, 0]
            look_at = [0, 0, -1]
            fov = 1
            [materials.mirror]
            type = "mirror"
            reflectance = {r}
            [[shapes]]
            type = "quad"
            corners = [[-100, -100, -1], [100, -100, -1], [100, 100, -1], [-100, 100, -1]]
            material = "mirror"
            emission = [1, 1, 1]
            [[shapes]]
            type = "quad"
            corners = [[-100, -100, 1], [-100, 100, 1], [100, 100, 1], [100, -100, 1]]
            material = "mirror"
            emission = [1, 1, 1]
            "#
        )
    };
    for f in both(&scene(&text(0.5)), engine) {
        assert_mean(&f, 2.0, "mirrors r = 0.5");
    }
    let start = Instant::now();
    let fs = both(&scene(&text(1.0)), engine);
    assert!(start.elapsed() < Duration::from_secs(30));
    assert!(fs.iter().all(|f| f.mean().iter().all(|p| p.is_finite())));
}

/// A tiny, very bright square light (side 2e-3, radiance 1e6): the plane below converges
/// to the closed-form irradiance, and no sample is non-finite.
#[rstest]
fn tiny_bright_light_converges_to_its_irradiance(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
) {
    let (half, h, le, rho) = (1e-3, 1.0, 1e6, 0.5);
    let s = scene(&square_light_scene(half, h, le, rho, 128));
    let expected = rho * square_light_irradiance(half, h, le) / std::f64::consts::PI;
    let [fe, fb] = both(&s, engine);
    assert_mean(&fe, expected, "tiny light (embree)");
    assert_mean(&fb, expected, "tiny light (bvh)");
}

/// The negative control of the `discarded == 0` checks above: a NaN planted in one
/// wall's BSDF value (its reflectance, set directly, which no scene file can do: the
/// loader rejects non-finite numbers, so no hook is compiled into the renderer) makes
/// paths that scatter there fault, and the guard discards and counts those samples as
/// non-finite throughput, on both backends and with every estimator. The rest of the
/// image stays finite.
#[rstest]
fn a_nan_in_a_bsdf_value_is_discarded_and_counted(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
) {
    let mut s = scene(BUILTIN_CORNELL_BOX);
    s.set_resolution(16, 16);
    s.settings.spp = 8;
    let green = s
        .info
        .material_names
        .iter()
        .position(|n| n == "green")
        .expect("the Cornell box's green material");
    s.materials[green] = Material::Diffuse(DiffuseMaterial {
        reflectance: Param::Constant(Rgb::new(0.1, f32::NAN, 0.1)),
    });
    for integrator in [
        IntegratorKind::Bsdf,
        IntegratorKind::Nee,
        IntegratorKind::Mis,
    ] {
        s.settings.integrator = integrator;
        for backend in AccelKind::ALL {
            let (film, stats) = common::render_on(&s, engine, *backend);
            let d = stats.discards;
            assert!(
                d.non_finite_throughput > 0 && d.non_finite_throughput < stats.samples,
                "{integrator:?} on {backend}: {d:?} of {} samples",
                stats.samples
            );
            assert_eq!(stats.discarded, d.total());
            assert!(film.mean().iter().all(|p| p.is_finite()));
        }
    }
}
