//! The estimators against each other: they must agree within the tolerance derived from
//! their measured variances, and MIS must beat both of its strategies where each fails.

use crate::common;

use common::{AccelKind, EngineKind};
use rstest::rstest;

use common::{render_on, render_threads, scene};
use renderer::film::Film;
use renderer::sampler::SamplerKind;
use renderer::scene::{builtin_cornell_box, IntegratorKind, RouletteKind, Scene};
use renderer::testing::ImageStats;

const Z_MAX: f64 = 4.0;

fn cornell(spp: u32) -> Scene {
    let mut s = builtin_cornell_box().unwrap();
    s.set_resolution(24, 24);
    s.settings.spp = spp;
    s.settings.sampler = SamplerKind::Independent;
    s
}

/// Compares image means and 4×4 block means (each block a z-test, Šidák-corrected).
fn assert_agree(a: &Scene, b: &Scene, what: &str, engine: EngineKind, accel: AccelKind) {
    let (fa, _) = render_on(a, engine, accel);
    let (fb, _) = render_on(b, engine, accel);
    assert_films_agree(&fa, &fb, what);
}

/// [`assert_agree`] on rendered films.
fn assert_films_agree(fa: &Film, fb: &Film, what: &str) {
    let (sa, sb) = (ImageStats::of(fa), ImageStats::of(fb));
    let z = sa.z_against(&sb);
    assert!(
        z.abs() < Z_MAX,
        "{what}: means {:.5} vs {:.5}, z = {z:.2}",
        sa.mean(),
        sb.mean()
    );
    // Block means catch errors that cancel over the whole image.
    let (w, h) = fa.resolution();
    let block = 6;
    let blocks = (w / block) * (h / block);
    // Two-sided normal quantile for p = 1e-3 / blocks (Šidák ≈ Bonferroni here).
    let z_block = 4.4;
    for by in 0..h / block {
        for bx in 0..w / block {
            let pick = |s: &ImageStats| s.region(w, |x, y| x / block == bx && y / block == by);
            let ((ma, va), (mb, vb)) = (pick(&sa), pick(&sb));
            let z = (ma - mb) / (va + vb).sqrt().max(1e-12);
            assert!(
                z.abs() < z_block,
                "{what}: block ({bx},{by}) of {blocks}: {ma:.4} vs {mb:.4}, z = {z:.2}"
            );
        }
    }
}

#[rstest]
fn bsdf_nee_and_mis_agree_on_the_cornell_box(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let mut mis = cornell(256);
    mis.settings.integrator = IntegratorKind::Mis;
    let mut nee = cornell(256);
    nee.settings.integrator = IntegratorKind::Nee;
    nee.settings.seed = 1;
    let mut bsdf = cornell(1024);
    bsdf.settings.integrator = IntegratorKind::Bsdf;
    bsdf.settings.seed = 2;
    assert_agree(&mis, &nee, "mis vs nee", engine, accel);
    assert_agree(&mis, &bsdf, "mis vs bsdf", engine, accel);
    assert_agree(&nee, &bsdf, "nee vs bsdf", engine, accel);
}

#[rstest]
fn russian_roulette_is_unbiased(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let mut off = cornell(256);
    off.settings.roulette = RouletteKind::Off;
    off.settings.max_depth = 24;
    for (i, rr) in [RouletteKind::Throughput, RouletteKind::Fixed(0.6)]
        .into_iter()
        .enumerate()
    {
        let mut on = cornell(256);
        on.settings.roulette = rr;
        on.settings.roulette_depth = 1;
        on.settings.max_depth = 24;
        on.settings.seed = 10 + i as u64;
        assert_agree(&off, &on, &format!("roulette {rr:?}"), engine, accel);
    }
}

/// A GGX conductor at α = 0.05 on a glossy floor, lit by two area lights of very
/// different size and power (a large panel with 24 times the power of a small square
/// close to the floor, and 89 times its area) and an environment: light pdfs far above,
/// near and far below the BSDF's, light choice probabilities from 0.42 (the environment)
/// down to 0.012 (each triangle of the small square), the environment also found by
/// escaping rays. BSDF sampling, NEE and MIS, each with its own seed, must agree in the
/// image mean and in every block.
const GLOSSY_LIGHTS: &str = r#"
    version = 1
    [render]
    resolution = [24, 24]
    max_depth = 3
    sampler = "independent"
    [camera]
    look_from = [0, 1.4, 4]
    look_at = [0, 0.3, 0]
    fov = 45
    [environment]
    radiance = [0.15, 0.18, 0.25]
    [materials.metal]
    type = "conductor"
    f0 = [0.95, 0.8, 0.6]
    roughness = 0.05
    [materials.floor]
    type = "glossy"
    diffuse = [0.4, 0.4, 0.35]
    specular = 0.3
    roughness = 0.15
    [materials.black]
    type = "diffuse"
    reflectance = 0
    [[shapes]]
    type = "quad"
    corners = [[-4, 0, 4], [4, 0, 4], [4, 0, -4], [-4, 0, -4]]
    material = "floor"
    [[shapes]]
    type = "sphere"
    center = [-0.3, 0.6, 0]
    radius = 0.6
    subdivisions = 3
    material = "metal"
    # large panel behind the sphere, facing the camera: power 8 (area × luminance)
    [[shapes]]
    type = "quad"
    corners = [[-2, 0.2, -2], [2, 0.2, -2], [2, 2.2, -2], [-2, 2.2, -2]]
    material = "black"
    emission = [1, 1, 1]
    # small square just above the floor, right of the sphere, facing down: power 0.33
    [[shapes]]
    type = "quad"
    corners = [[0.5, 0.6, 0.5], [0.8, 0.6, 0.5], [0.8, 0.6, 0.8], [0.5, 0.6, 0.8]]
    material = "black"
    emission = [4, 3.6, 3.2]
"#;

#[rstest]
fn bsdf_nee_and_mis_agree_on_glossy_surfaces_with_several_lights(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let with = |integrator, spp, seed| {
        let mut s = scene(GLOSSY_LIGHTS);
        s.settings.integrator = integrator;
        s.settings.spp = spp;
        s.settings.seed = seed;
        s
    };
    // (The scene's light is chosen spatially now; the figures below were measured when
    // it was chosen by power.) Sample counts: NEE alone is unbiased but heavy-tailed
    // here (the sharp lobe rarely points at a sampled light point): with 256 samples
    // its worst block reached |z| 3.8 in 6 seeds, with 4096 at most 3.5 in 12. Measured
    // power with these counts and seeds: the balance heuristic in `next_event` only
    // fails "mis vs nee" at z 6.9, in `emission` only "mis vs bsdf" at z -5.3; a
    // uniform light choice pmf in the MIS bookkeeping only (`LightSampler::pmf`) fails
    // a block at z 6.7, in light sampling only (`LightSampler::sample`) the image at z
    // -54.
    let (mis, _) = render_on(&with(IntegratorKind::Mis, 1024, 0), engine, accel);
    let (nee, _) = render_on(&with(IntegratorKind::Nee, 4096, 1), engine, accel);
    let (bsdf, _) = render_on(&with(IntegratorKind::Bsdf, 4096, 2), engine, accel);
    assert_films_agree(&mis, &nee, "mis vs nee");
    assert_films_agree(&mis, &bsdf, "mis vs bsdf");
    assert_films_agree(&nee, &bsdf, "nee vs bsdf");
}

/// The light chosen by its estimated contribution at the receiver (the default here: two
/// emitters and a sky) and by power give the same image, with light sampling alone (NEE,
/// where the choice weighs every sample) and with MIS (where the choice's pmf also
/// weighs the emission BSDF sampling finds); and the spatial choice is less noisy.
#[rstest]
fn spatial_and_power_light_choices_agree(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    use renderer::light::LightChoice;
    for integrator in [IntegratorKind::Nee, IntegratorKind::Mis] {
        let with = |choice, seed| {
            let mut s = scene(GLOSSY_LIGHTS);
            s.settings.integrator = integrator;
            s.settings.spp = 1024;
            s.settings.seed = seed;
            s.set_light_choice(choice);
            s
        };
        let spatial = with(LightChoice::Spatial, 0);
        assert!(spatial.lights.sampler().is_spatial());
        let (fs, _) = render_on(&spatial, engine, accel);
        let (fp, _) = render_on(&with(LightChoice::Power, 1), engine, accel);
        assert_films_agree(&fs, &fp, &format!("{integrator:?}: spatial vs power"));
        let (ss, sp) = (ImageStats::of(&fs), ImageStats::of(&fp));
        assert!(
            ss.standard_error() < sp.standard_error(),
            "{integrator:?}: standard error {} (spatial) vs {} (power)",
            ss.standard_error(),
            sp.standard_error()
        );
    }
}

/// A glossy floor reflecting a large dim light (BSDF sampling wins) and a small bright
/// light (light sampling wins): MIS has lower variance than either strategy alone.
#[rstest]
fn mis_beats_both_strategies_with_small_and_large_lights(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let base = r#"
        version = 1
        [render]
        resolution = [24, 24]
        spp = 64
        max_depth = 2
        sampler = "independent"
        [camera]
        look_from = [0, 1.5, 4]
        look_at = [0, 0, 0]
        fov = 50
        [materials.glossy]
        type = "conductor"
        f0 = 0.9
        roughness = 0.05
        [materials.diffuse]
        type = "diffuse"
        reflectance = 0.7
        [materials.black]
        type = "diffuse"
        reflectance = 0
        [[shapes]]
        type = "quad"
        corners = [[-3, 0, 3], [3, 0, 3], [3, 0, -3], [-3, 0, -3]]
        material = "glossy"
        [[shapes]]
        type = "quad"
        corners = [[-3, 0, -1], [0, 0, -1], [0, 3, -1], [-3, 3, -1]]
        material = "diffuse"
        # large dim light, seen in the glossy floor
        [[shapes]]
        type = "quad"
        corners = [[0.2, 0.2, -2], [3, 0.2, -2], [3, 3, -2], [0.2, 3, -2]]
        material = "black"
        emission = [1, 1, 1]
        # small bright light, lighting the diffuse wall
        [[shapes]]
        type = "sphere"
        center = [-1.5, 1.5, 0]
        radius = 0.03
        subdivisions = 2
        material = "black"
        emission = [3000, 3000, 3000]
    "#;
    let render = |integrator, seed| {
        let mut s = scene(base);
        s.settings.integrator = integrator;
        s.settings.seed = seed;
        ImageStats::of(&render_on(&s, engine, accel).0)
    };
    // The variances are compared on common random numbers (one seed): a paired
    // comparison, far less noisy than one of independent renders (with independent seeds
    // MIS and NEE came out in either order).
    let (bsdf, nee, mis) = (
        render(IntegratorKind::Bsdf, 0),
        render(IntegratorKind::Nee, 0),
        render(IntegratorKind::Mis, 0),
    );
    let var = |s: &ImageStats| s.pixel_var.iter().sum::<f64>();
    let (vb, vn, vm) = (var(&bsdf), var(&nee), var(&mis));
    assert!(
        vm < vb && vm < vn,
        "summed pixel variance: bsdf {vb:.3e}, nee {vn:.3e}, mis {vm:.3e}"
    );
    // Lower variance is worth nothing with a wrong mean: the three agree, by z-tests on
    // independent renders (common random numbers would hide a difference) with more
    // samples (at 64 the standard error is 15% of the mean, the light's pixels being so
    // noisy; at 1024 it is 4%). Measured power: a light sample pdf off by a constant
    // factor (choice pmf 0.5) gives z ≈ 5; subtle MIS weight errors are not visible
    // here, they are the glossy test's job.
    let render = |integrator, seed| {
        let mut s = scene(base);
        s.settings.integrator = integrator;
        s.settings.seed = seed;
        s.settings.spp = 1024;
        ImageStats::of(&render_on(&s, engine, accel).0)
    };
    let (bsdf, nee, mis) = (
        render(IntegratorKind::Bsdf, 1),
        render(IntegratorKind::Nee, 2),
        render(IntegratorKind::Mis, 3),
    );
    for (a, b, what) in [
        (&bsdf, &mis, "bsdf vs mis"),
        (&nee, &mis, "nee vs mis"),
        (&bsdf, &nee, "bsdf vs nee"),
    ] {
        let z = a.z_against(b);
        assert!(
            z.abs() < Z_MAX,
            "{what}: means {:.5} vs {:.5}, z = {z:.2}",
            a.mean(),
            b.mean()
        );
    }
}

#[rstest]
fn images_are_identical_for_any_thread_count(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    for sampler in [
        SamplerKind::Sobol,
        SamplerKind::Independent,
        SamplerKind::Multijitter,
    ] {
        let mut s = cornell(8);
        s.settings.sampler = sampler;
        let (a, _) = render_threads(&s, engine, accel, 1);
        let (b, _) = render_threads(&s, engine, accel, 2);
        let (c, _) = render_threads(&s, engine, accel, 3);
        assert_eq!(a.mean(), b.mean());
        assert_eq!(a.mean(), c.mean());
        assert_eq!(a.variance_of_mean(), b.variance_of_mean());
    }
}

#[rstest]
fn every_tile_is_rendered_once_and_busy_time_fits_in_the_threads_wall_time(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let s = cornell(8);
    let (reference, one) = render_threads(&s, engine, accel, 1);
    for threads in [2, 3] {
        let (film, stats) = render_threads(&s, engine, accel, threads);
        assert_eq!(film.mean(), reference.mean());
        // Ray counts are per tile: a tile rendered twice or not at all would change them.
        assert_eq!(
            (stats.rays.intersect, stats.rays.shadow),
            (one.rays.intersect, one.rays.shadow)
        );
        assert_eq!(stats.threads, threads);
        let u = stats.utilisation();
        assert!(
            stats.busy > std::time::Duration::ZERO && u > 0.0 && u <= 1.0,
            "utilisation {u}"
        );
    }
}

#[rstest]
fn zero_aperture_thin_lens_equals_pinhole(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let pinhole = builtin_cornell_box().unwrap();
    let text = renderer::scene::BUILTIN_CORNELL_BOX.replace(
        "fov = 39",
        "fov = 39\nlens_radius = 0.0\nfocus_distance = 2.5",
    );
    let lens0 = scene(&text);
    let mut a = pinhole;
    a.set_resolution(16, 16);
    a.settings.spp = 4;
    let mut b = lens0;
    b.set_resolution(16, 16);
    b.settings.spp = 4;
    assert_eq!(
        render_on(&a, engine, accel).0.mean(),
        render_on(&b, engine, accel).0.mean()
    );
    // And a real aperture changes the image.
    let mut c = scene(&renderer::scene::BUILTIN_CORNELL_BOX.replace(
        "fov = 39",
        "fov = 39\nlens_radius = 0.2\nfocus_distance = 2.5",
    ));
    c.set_resolution(16, 16);
    c.settings.spp = 4;
    assert_ne!(
        render_on(&a, engine, accel).0.mean(),
        render_on(&c, engine, accel).0.mean()
    );
}
