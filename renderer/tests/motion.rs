//! Motion blur end to end: analytic blur profiles, motion that should not change anything,
//! rotations that keep their shape, shutter edge cases, time ranges, and moving lights.

use crate::common;

use common::{AccelKind, EngineKind};
use rstest::rstest;

use common::{embree, render_on, scene};
use glam::Vec3;
use renderer::accel::Accel;
use renderer::geometry::Ray;
use renderer::scene::IntegratorKind;
use renderer::testing::ImageStats;

const Z_MAX: f64 = 4.5;

/// Camera 10 units above the plane z = 0 looking down, 64×8 pixels, the image spanning
/// x ∈ [-w/2, w/2] at the plane.
fn top_view(extra: &str, spp: u32) -> String {
    format!(
        r#"
        version = 1
        [render]
        resolution = [64, 8]
        spp = {spp}
        max_depth = 1
        sampler = "independent"
        [camera]
        look_from = [0, 0, 10]
        look_at = [0, 0, 0]
        up = [0, 1, 0]
        fov = 5
        {extra}
        "#
    )
}

/// Half the image height at the plane (fov 5° vertical, 10 units away); the width is 8×.
fn half_height() -> f64 {
    10.0 * (2.5f64).to_radians().tan()
}

/// An emissive strip [x0, x0 + width] (full height), moving by `dx` over [0, 1].
fn strip(x0: f64, width: f64, dx: f64) -> String {
    let h = 3.0;
    format!(
        r#"
        [[shapes]]
        type = "quad"
        corners = [[{x0}, -{h}, 0], [{x1}, -{h}, 0], [{x1}, {h}, 0], [{x0}, {h}, 0]]
        emission = [1, 1, 1]
        motion = [{{ translate = [0, 0, 0] }}, {{ translate = [{dx}, 0, 0] }}]
        "#,
        x1 = x0 + width
    )
}

/// Fraction of the shutter in which point x is inside the moving strip.
fn coverage(x: f64, x0: f64, width: f64, dx: f64) -> f64 {
    // Covered while x0 + dx·t ≤ x ≤ x0 + width + dx·t.
    let (lo, hi) = ((x - x0 - width) / dx, (x - x0) / dx);
    (hi.min(1.0) - lo.max(0.0)).max(0.0)
}

#[rstest]
fn moving_quad_blurs_into_the_box_filtered_coverage(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let (x0, width, dx) = (-1.0, 0.5, 1.2);
    let s = scene(&top_view(&strip(x0, width, dx), 256));
    let (film, _) = render_on(&s, engine, accel);
    let st = ImageStats::of(&film);
    let (w, h) = film.resolution();
    let half_w = half_height() * w as f64 / h as f64;
    for px in 0..w {
        // Pixel column px covers x ∈ [a, b] on the plane; box filter = average over it.
        let a = -half_w + 2.0 * half_w * px as f64 / w as f64;
        let b = a + 2.0 * half_w / w as f64;
        let n = 2000;
        let expected = (0..n)
            .map(|i| coverage(a + (b - a) * (i as f64 + 0.5) / n as f64, x0, width, dx))
            .sum::<f64>()
            / n as f64;
        let m = (0..h)
            .map(|py| st.pixel_mean[(py * w + px) as usize])
            .sum::<f64>()
            / h as f64;
        // Each sample is 1 (strip) or 0 (black): Bernoulli with the expected coverage, so
        // the standard error of the column mean is known exactly.
        let n = (h * s.settings.spp) as f64;
        let se = (expected * (1.0 - expected) / n).sqrt();
        if se == 0.0 {
            assert_eq!(m, expected, "column {px}");
        } else {
            let z = (m - expected) / se;
            assert!(
                z.abs() < Z_MAX,
                "column {px}: {m:.4} ± {se:.4}, expected {expected:.4}"
            );
        }
    }
}

#[rstest]
fn motion_whose_keys_are_all_equal_is_the_static_shape(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let moving = scene(&top_view(
        r#"
        [[shapes]]
        type = "quad"
        corners = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
        emission = [1, 1, 1]
        motion = [{ translate = [0.3, 0, 0] }, { translate = [0.3, 0, 0] }, { translate = [0.3, 0, 0] }]
        "#,
        16,
    ));
    let fixed = scene(&top_view(
        r#"
        [[shapes]]
        type = "quad"
        corners = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
        emission = [1, 1, 1]
        transform = { translate = [0.3, 0, 0] }
        "#,
        16,
    ));
    assert!(!moving.has_motion());
    assert_eq!(
        render_on(&moving, engine, accel).0.mean(),
        render_on(&fixed, engine, accel).0.mean()
    );
}

#[rstest]
fn deforming_keys_that_are_equal_are_static(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let toml = |keys: &str| {
        format!(
            r#"
            version = 1
            [camera]
            look_from = [0, 1, 3.9]
            look_at = [0, 1, 0]
            [render]
            resolution = [16, 16]
            spp = 4
            [[shapes]]
            type = "mesh"
            {keys}
            "#
        )
    };
    let a = scene(&toml(
        r#"keys = ["cornell-box/CornellBox-Original.obj", "cornell-box/CornellBox-Original.obj"]"#,
    ));
    let b = scene(&toml(r#"file = "cornell-box/CornellBox-Original.obj""#));
    assert!(a.geometry.meshes.iter().all(|m| m.keys.len() == 1));
    assert_eq!(
        render_on(&a, engine, accel).0.mean(),
        render_on(&b, engine, accel).0.mean()
    );
}

/// The shipped killeroo pair loaded as authored (two key shapes) with and without
/// `rigid_keys`: its two killeroos only translate, so by default each is its first key
/// under a moving instance whose translation carries every vertex onto its second key
/// (within 9 ulps of the largest coordinate: the pair deviates by up to 4.2, the detection
/// allows 16), while the floor, wall and lamp stay static. Rendered
/// with the same seed, the two forms make the same image but where a path grazes an edge
/// (their hit points differ in the last bits), on either engine and backend.
#[rstest]
fn key_shapes_that_only_translate_are_traced_as_moving_instances(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let path = common::scenes_dir().join("killeroo-moving/killeroo-moving.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let load = |text: &str| {
        let mut s = renderer::scene::load_scene_str(text, &path).unwrap_or_else(|e| panic!("{e}"));
        s.set_resolution(48, 48);
        s.settings.spp = 8;
        s
    };
    let rigid = load(&text);
    let deforming = load(&text.replace("type = \"mesh\"", "type = \"mesh\"\nrigid_keys = false"));
    let (rg, dg) = (&rigid.geometry, &deforming.geometry);
    assert!(dg.instances.is_empty());
    assert_eq!(rg.instances.len(), 2, "the two killeroos");
    assert_eq!(rg.meshes.len(), dg.meshes.len());
    assert!(rg.meshes.iter().all(|m| m.keys.len() == 1));
    let shading = &rigid.shading;
    for (m, (r, d)) in rg.meshes.iter().zip(&dg.meshes).enumerate() {
        assert_eq!(r.keys[0], d.keys[0], "mesh {m}: the first key");
        let Some(i) = shading[m].instance else {
            assert_eq!(d.keys.len(), 1, "mesh {m}: static in both forms");
            continue;
        };
        let t = rg.instances[i as usize].keys[1].translation;
        assert!(t.length() > 10.0, "mesh {m}: a killeroo moves ({t})");
        let largest = d
            .keys
            .iter()
            .flatten()
            .fold(0f32, |a, p| a.max(p.abs().max_element()));
        for (a, b) in d.keys[0].iter().zip(&d.keys[1]) {
            let off = (*a + t - *b).abs().max_element();
            assert!(
                off <= 9.0 * f32::EPSILON * largest,
                "mesh {m}: {a} + {t} is {off} from {b}"
            );
        }
    }
    let (a, _) = render_on(&rigid, engine, accel);
    let (b, _) = render_on(&deforming, engine, accel);
    let near = common::fraction_within_1e4(&a, &b);
    assert!(
        near > 0.95,
        "only {:.1} % of the pixels within 1e-4",
        100.0 * near
    );
    let z = ImageStats::of(&a).z_against(&ImageStats::of(&b));
    assert!(z.abs() < Z_MAX, "z = {z}");
}

/// Key shapes are traced as a moving instance (by their offset) only where every vertex's
/// offset agrees with the mean offset within the bound (16 ulps of the largest
/// coordinate): one vertex
/// off by 1e-3 of the mesh's size, or normals that turn, keep the mesh deforming.
#[test]
fn key_shapes_that_deform_even_slightly_stay_deforming() {
    let dir = tempfile::tempdir().unwrap();
    let quad = |dx: f32, last: f32, nz: f32| {
        format!(
            "v {} 0 0\nv {} 0 0\nv {} 1 0\nv {} 1 {last}\nvn 0 0 1\nvn 0 0 1\nvn 0 0 1\nvn 0 {} {nz}\n\
             f 1//1 2//2 3//3\nf 2//2 4//4 3//3\n",
            dx,
            1.0 + dx,
            dx,
            1.0 + dx,
            (1.0 - nz * nz).sqrt(),
        )
    };
    let load = |second: &str| {
        std::fs::write(dir.path().join("a.obj"), quad(0.0, 0.0, 1.0)).unwrap();
        std::fs::write(dir.path().join("b.obj"), second).unwrap();
        let text = r#"
            version = 1
            [camera]
            look_from = [0.5, 0.5, 3]
            look_at = [0.5, 0.5, 0]
            shutter = [0, 1]
            [[shapes]]
            type = "mesh"
            keys = ["a.obj", "b.obj"]
        "#;
        let s = renderer::scene::load_scene_str(text, &dir.path().join("s.toml"))
            .unwrap_or_else(|e| panic!("{e}"));
        let g = &s.geometry;
        if let Some(i) = g.instances.first() {
            let t = i.keys[1].translation;
            assert!(
                (t - Vec3::new(0.25, 0.0, 0.0)).length() < 1e-6,
                "translation {t}"
            );
        }
        (g.instances.len(), g.meshes[0].keys.len())
    };
    // A translation by 0.25, to the files' rounding: one instance over a one-key mesh.
    assert_eq!(load(&quad(0.25, 0.0, 1.0)), (1, 1));
    // The same but for one vertex 1e-3 out of the plane, or one normal turned.
    assert_eq!(load(&quad(0.25, 1e-3, 1.0)), (0, 2));
    assert_eq!(load(&quad(0.25, 0.0, 0.96)), (0, 2));
}

#[rstest]
fn spinning_bar_keeps_its_length_at_every_time(
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    // A thin quad bar from x = 1 to x = 2, turning half a turn about z.
    let s = scene(
        r#"
        version = 1
        [camera]
        look_from = [0, 0, 10]
        look_at = [0, 0, 0]
        [[shapes]]
        type = "quad"
        corners = [[1, -0.05, 0], [2, -0.05, 0], [2, 0.05, 0], [1, 0.05, 0]]
        motion = [
          { rotate = [0, 0, 1, 0] },
          { rotate = [0, 0, 1, 60] },
          { rotate = [0, 0, 1, 120] },
          { rotate = [0, 0, 1, 180] },
        ]
        "#,
    );
    match accel {
        AccelKind::Embree => check_spinning_bar(&s, &embree(&s)),
        AccelKind::Bvh => {
            check_spinning_bar(&s, &renderer::accel::bvh::BvhAccel::build(&s.geometry))
        }
    }
}

/// Rays at points of the bar rotated to their time hit it, and only them; hit points lie on
/// the rotated bar.
fn check_spinning_bar<A: Accel>(s: &renderer::scene::Scene, accel: &A) {
    let mut hits = 0;
    for i in 0..2000 {
        let time = (i as f32 + 0.5) / 2000.0;
        let angle = std::f32::consts::PI * time;
        // A point along the rotated bar, at a radius that varies with i.
        let r = 0.9 + 1.2 * ((i * 7919) % 1000) as f32 / 1000.0;
        let p = Vec3::new(angle.cos(), angle.sin(), 0.0) * r;
        let ray = Ray::new(p + Vec3::Z * 5.0, -Vec3::Z, time);
        let hit = accel.intersect(&ray, f32::INFINITY);
        if (r - 1.0).abs() > 1e-3 && (r - 2.0).abs() > 1e-3 {
            assert_eq!(hit.is_some(), (1.0..=2.0).contains(&r), "r {r} t {time}");
        }
        if let Some(h) = hit {
            hits += 1;
            // The shading point (reconstructed from barycentrics at the ray's time) lies on
            // the analytically rotated bar.
            let it = s.interaction(&ray, &h);
            let q = it.sp.p;
            assert!(q.z.abs() < 1e-4, "{q}");
            let along = q.truncate().dot(glam::Vec2::new(angle.cos(), angle.sin()));
            let across = q
                .truncate()
                .perp_dot(glam::Vec2::new(angle.cos(), angle.sin()));
            assert!(
                (along - r).abs() < 2e-3 && across.abs() < 2e-3,
                "t {time}: {q} vs r {r}"
            );
            assert!(it.sp.n.z.abs() > 0.999);
        }
    }
    assert!(hits > 1000);
}

#[rstest]
fn zero_length_shutter_is_a_still_image_at_that_time(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let (x0, width, dx) = (-1.0, 0.5, 1.2);
    for t in [0.0, 0.3, 1.0] {
        let moving = scene(
            &top_view(&strip(x0, width, dx), 8)
                .replace("fov = 5", &format!("fov = 5\nshutter = [{t}, {t}]")),
        );
        let still = scene(&top_view(
            &strip(x0 + dx * t, width, 0.0)
                .replace("translate = [0, 0, 0] }}", "translate = [0, 0, 0] }"),
            8,
        ));
        let (a, b) = (
            render_on(&moving, engine, accel).0.mean(),
            render_on(&still, engine, accel).0.mean(),
        );
        // Equal up to sub-pixel rounding of the interpolated edge.
        let differing = a
            .iter()
            .zip(&b)
            .filter(|(p, q)| (**p - **q).abs().max_element() > 1e-6)
            .count();
        assert!(
            differing <= a.len() / 50,
            "t = {t}: {differing} pixels differ"
        );
        // And the moving strip at t is not where it is at other times.
        let blur: f32 = a.iter().map(|p| p.x).sum::<f32>() / a.len() as f32;
        let expected = (width / (2.0 * half_height() * 8.0)) as f32;
        assert!(
            (blur - expected).abs() < 0.2 * expected,
            "t = {t}: mean {blur} vs {expected}"
        );
    }
}

#[rstest]
fn shape_existing_for_half_the_shutter_has_half_the_coverage(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let s = scene(&top_view(
        r#"
        [[shapes]]
        type = "quad"
        corners = [[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0]]
        emission = [1, 1, 1]
        time_range = [0.25, 0.75]
        "#,
        64,
    ));
    let st = ImageStats::of(&render_on(&s, engine, accel).0);
    let z = (st.mean() - 0.5) / st.standard_error();
    assert!(
        z.abs() < Z_MAX,
        "mean {} ± {}",
        st.mean(),
        st.standard_error()
    );
}

/// A diffuse floor (y = 0) lit only by a one-sided square emitter of half-size `half` at
/// y = 1 facing down, seen from above so that the camera sees the emitter's unlit back;
/// `extra` adds keys (motion, time range) to the emitter.
fn floor_under_light(width: u32, half: f32, extra: &str) -> String {
    format!(
        r#"
        version = 1
        [render]
        resolution = [{width}, 16]
        spp = 256
        max_depth = 2
        sampler = "independent"
        [camera]
        look_from = [0, 3, 6]
        look_at = [0, 0, 0]
        fov = 50
        [materials.floor]
        type = "diffuse"
        reflectance = 0.8
        [materials.black]
        type = "diffuse"
        reflectance = 0
        [[shapes]]
        type = "quad"
        corners = [[-5, 0, 5], [5, 0, 5], [5, 0, -5], [-5, 0, -5]]
        material = "floor"
        [[shapes]]
        type = "quad"
        corners = [[-{half}, 1, -{half}], [{half}, 1, -{half}], [{half}, 1, {half}], [-{half}, 1, {half}]]
        material = "black"
        emission = [5, 5, 5]
        {extra}
    "#
    )
}

/// Renders `base` with light sampling only and with BSDF sampling only (another seed) and
/// asserts that both see the same, non-zero, light on the floor; returns both images.
fn nee_matches_bsdf(base: &str, engine: EngineKind, accel: AccelKind) -> (ImageStats, ImageStats) {
    let mut nee = scene(base);
    nee.settings.integrator = IntegratorKind::Nee;
    let mut bsdf = scene(base);
    bsdf.settings.integrator = IntegratorKind::Bsdf;
    bsdf.settings.seed = 5;
    let (sn, sb) = (
        ImageStats::of(&render_on(&nee, engine, accel).0),
        ImageStats::of(&render_on(&bsdf, engine, accel).0),
    );
    let z = sn.z_against(&sb);
    assert!(
        z.abs() < Z_MAX,
        "nee {} vs bsdf {} (z {z:.2})",
        sn.mean(),
        sb.mean()
    );
    // The camera sees only the light's unlit back and the floor: light on the floor is
    // what is being compared (a light facing away would make both estimates zero).
    assert!(
        sn.mean() > 0.02 && sb.mean() > 0.02,
        "{} {}",
        sn.mean(),
        sb.mean()
    );
    (sn, sb)
}

#[rstest]
fn moving_area_light_is_sampled_where_it_is(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let (sn, sb) = nee_matches_bsdf(
        &floor_under_light(
            24,
            0.5,
            "motion = [{ translate = [-2, 0, 0] }, { translate = [2, 0, 0] }]",
        ),
        engine,
        accel,
    );
    // Left and right halves agree too (a light sampled at the wrong time would shift
    // light from one side to the other).
    let half = |s: &ImageStats, left: bool| s.region(24, |x, _| (x < 12) == left);
    for left in [true, false] {
        let ((a, va), (b, vb)) = (half(&sn, left), half(&sb, left));
        assert!(
            ((a - b) / (va + vb).sqrt()).abs() < Z_MAX,
            "half {left}: {a} vs {b}"
        );
    }
}

#[rstest]
fn light_existing_for_half_the_shutter_lights_half_the_time(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    // Light sampling must not pick the emitter at times it does not exist: NEE would then
    // light the floor for the whole shutter while BSDF sampling sees the light half of it.
    nee_matches_bsdf(
        &floor_under_light(16, 1.0, "time_range = [0.0, 0.5]"),
        engine,
        accel,
    );
}
