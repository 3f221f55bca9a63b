//! Known-answer renders: every estimator on scenes whose radiance is known in closed form.
//! Pass criteria are z-tests with the standard error measured from the render itself
//! (independent sampler, so that per-pixel variances are unbiased estimates).

use crate::common;

use common::{AccelKind, EngineKind};
use rstest::rstest;

use common::{render_on, scene};
use renderer::scene::IntegratorKind;
use renderer::testing::{square_light_irradiance, square_light_scene, ImageStats};

/// |z| above this fails; with ~20 z-tests in this file, a correct renderer fails one by
/// chance with probability ≈ 20·6e-5 ≈ 1e-3 (two-sided normal tail at 4).
const Z_MAX: f64 = 4.0;

fn assert_mean(stats: &ImageStats, expected: f64, what: &str) {
    let z = (stats.mean() - expected) / stats.standard_error().max(1e-12);
    assert!(
        z.abs() < Z_MAX,
        "{what}: mean {:.5} ± {:.5}, expected {expected:.5} (z = {z:.2})",
        stats.mean(),
        stats.standard_error()
    );
}

const INTEGRATORS: [IntegratorKind; 3] = [
    IntegratorKind::Bsdf,
    IntegratorKind::Nee,
    IntegratorKind::Mis,
];

/// A white furnace: an albedo-1 diffuse sphere in a uniform environment of radiance 1 is
/// invisible; every pixel has radiance 1 (in expectation). Also with the sphere's
/// normals turned inwards, so that it is shaded from the back of its winding: the sky's
/// sampling follows the side lit, and MIS must weigh it with the same side.
#[rstest]
fn white_furnace_diffuse_sphere(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
    #[values(false, true)] inward: bool,
) {
    let mut s = scene(&format!(
        r#"
        version = 1
        [render]
        resolution = [24, 24]
        spp = 64
        max_depth = 64
        sampler = "independent"
        [camera]
        look_from = [0, 0, 4]
        look_at = [0, 0, 0]
        fov = 35
        [environment]
        radiance = [1, 1, 1]
        [materials.white]
        type = "diffuse"
        reflectance = 1.0
        [[shapes]]
        type = "sphere"
        center = [0, 0, 0]
        radius = 1
        material = "white"
        flip_normals = {inward}
        "#
    ));
    for integrator in INTEGRATORS {
        s.settings.integrator = integrator;
        let (film, stats) = render_on(&s, engine, accel);
        assert_eq!(stats.discarded, 0);
        assert_mean(
            &ImageStats::of(&film),
            1.0,
            &format!("furnace {integrator:?}, normals inward: {inward}"),
        );
    }
}

/// A glass sphere in the furnace is invisible too: refraction scales radiance by 1/η² going
/// in and η² coming out, and Fresnel splits energy without loss.
#[rstest]
fn white_furnace_glass_sphere(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let s = scene(
        r#"
        version = 1
        [render]
        resolution = [24, 24]
        spp = 64
        max_depth = 100
        sampler = "independent"
        [camera]
        look_from = [0, 0, 4]
        look_at = [0, 0, 0]
        fov = 35
        [environment]
        radiance = [1, 1, 1]
        [materials.glass]
        type = "dielectric"
        eta = 1.5
        [[shapes]]
        type = "sphere"
        center = [0, 0, 0]
        radius = 1
        subdivisions = 5
        material = "glass"
        "#,
    );
    let (film, _) = render_on(&s, engine, accel);
    assert_mean(&ImageStats::of(&film), 1.0, "glass furnace");
}

/// Inside a closed sphere of albedo a emitting Le everywhere, radiance is Le / (1 - a).
#[rstest]
fn closed_emitting_sphere(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let mut s = scene(
        r#"
        version = 1
        [render]
        resolution = [16, 16]
        spp = 64
        max_depth = 1000
        sampler = "independent"
        [camera]
        look_from = [0, 0, 0]
        look_at = [0, 0, -1]
        fov = 90
        [materials.grey]
        type = "diffuse"
        reflectance = 0.5
        [[shapes]]
        type = "sphere"
        center = [0, 0, 0]
        radius = 1
        material = "grey"
        emission = [0.5, 0.5, 0.5]
        flip_normals = true
        "#,
    );
    for integrator in INTEGRATORS {
        s.settings.integrator = integrator;
        let (film, _) = render_on(&s, engine, accel);
        assert_mean(
            &ImageStats::of(&film),
            1.0,
            &format!("emitting sphere {integrator:?}"),
        );
    }
}

/// A diffuse floor under a square light: the point below the light's centre has
/// irradiance E = π·Le·F (four corner rectangles), so radiance ρ·E/π.
#[rstest]
fn plane_under_square_light(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let (half, h, le, rho) = (0.5, 1.0, 4.0, 0.8);
    let mut s = scene(&square_light_scene(half, h, le, rho, 256));
    let expected = rho * square_light_irradiance(half, h, le) / std::f64::consts::PI;
    for integrator in INTEGRATORS {
        s.settings.integrator = integrator;
        let (film, _) = render_on(&s, engine, accel);
        assert_mean(
            &ImageStats::of(&film),
            expected,
            &format!("square light {integrator:?}"),
        );
    }
}

/// Seen from behind, a one-sided light is black; two-sided it shines both ways.
#[rstest]
fn one_sided_light_is_black_from_behind(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let toml = |two_sided: bool| {
        format!(
            r#"
            version = 1
            [render]
            resolution = [8, 8]
            spp = 4
            [camera]
            look_from = [0, 2, 0]
            look_at = [0, 0, 0]
            up = [0, 0, -1]
            fov = 10
            [[shapes]]
            type = "quad"
            corners = [[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]]
            emission = [1, 1, 1]
            two_sided = {two_sided}
            "#
        )
    };
    // The quad's corners run clockwise seen from above: its front faces down.
    let (film, _) = render_on(&scene(&toml(false)), engine, accel);
    assert!(film.mean().iter().all(|p| *p == glam::Vec3::ZERO));
    let (film, _) = render_on(&scene(&toml(true)), engine, accel);
    assert!(film
        .mean()
        .iter()
        .all(|p| (*p - glam::Vec3::ONE).abs().max_element() < 1e-6));
}
