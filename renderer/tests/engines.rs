//! The wavefront engine against the path engine: the same estimator and the same random
//! numbers per (pixel, sample, dimension), so the same image. On the Rust BVH, whose batch
//! queries are its single queries, the films must be identical bit for bit; on Embree,
//! whose packets may take other kernels than single rays on some ISAs, they must be
//! identical or agree within the statistical tolerance.

use crate::common;

use common::{shipped_scenes, RenderTask};
use renderer::accel::backend::{AccelKind, Backend};
use renderer::accel::BuildOptions;
use renderer::engine::Engine;
use renderer::film::Film;
use renderer::integrator::{LaneKernel, PathEngine, VertexNumbers, WavefrontEngine};
use renderer::render::RenderStats;
use renderer::sampler::SamplerKind;
use renderer::testing::ImageStats;

fn render<E: Engine>(
    scene: &renderer::scene::Scene,
    backend: &Backend,
    engine: &E,
) -> (Film, RenderStats) {
    backend.run(RenderTask { scene, engine })
}

#[test]
fn wavefront_engine_matches_the_path_engine_on_every_shipped_scene() {
    let wavefront = WavefrontEngine {
        batch: 256,
        ..Default::default()
    };
    let scenes = shipped_scenes();
    assert!(scenes.len() >= 12, "only {} scenes loaded", scenes.len());
    for (file, mut scene) in scenes {
        scene.set_resolution(24, 24);
        scene.settings.spp = 4;
        // The scene's own sampler, then the others.
        let own = scene.settings.sampler;
        let samplers = [own].into_iter().chain(
            [
                SamplerKind::Independent,
                SamplerKind::Sobol,
                SamplerKind::Multijitter,
            ]
            .into_iter()
            .filter(|&s| s != own),
        );
        for kind in AccelKind::ALL {
            let backend = Backend::build(*kind, &scene.geometry, &BuildOptions::default(), 0)
                .expect("backend");
            for sampler in samplers.clone() {
                scene.settings.sampler = sampler;
                let (a, sa) = render(&scene, &backend, &PathEngine);
                let (b, sb) = render(&scene, &backend, &wavefront);
                assert_eq!(
                    sa.discarded,
                    sb.discarded,
                    "{}, {sampler:?}",
                    file.display()
                );
                if a == b {
                    continue;
                }
                assert_eq!(
                *kind,
                AccelKind::Embree,
                "{}, {sampler:?}: the Rust BVH's batches are its single queries, yet the images \
                 differ",
                file.display()
            );
                let z = ImageStats::of(&b).z_against(&ImageStats::of(&a));
                assert!(
                    z.abs() < 4.0,
                    "{}, {sampler:?} on Embree: z = {z:.2}",
                    file.display()
                );
            }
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
        let film = pool.install(|| {
            render(
                &scene,
                &backend,
                &WavefrontEngine {
                    batch,
                    ..Default::default()
                },
            )
            .0
        });
        assert!(
            film == reference,
            "{threads} threads, batch {batch}: the image differs"
        );
    }
}

/// The wavefront engine's kernel specialised on a scene of diffuse materials only (no
/// switch over material kinds) against its general kernel: the same arithmetic, so the
/// same image bit for bit, on both backends.
#[test]
fn the_diffuse_only_kernel_makes_the_general_kernels_image() {
    let mut scene = common::scene(
        r#"
        version = 1
        [render]
        resolution = [32, 24]
        spp = 4
        [camera]
        look_from = [0, 1, 6.8]
        look_at = [0, 1, 0]
        fov = 19.5
        [[shapes]]
        type = "mesh"
        file = "cornell-box/CornellBox-Original.obj"
        "#,
    );
    scene.settings.roulette_depth = 2;
    let features = renderer::integrator::SceneFeatures::of(&scene);
    assert!(features.diffuse_only, "the scene must exercise the kernel");
    for kind in AccelKind::ALL {
        let backend =
            Backend::build(*kind, &scene.geometry, &BuildOptions::default(), 0).expect("backend");
        let general = WavefrontEngine {
            specialise: false,
            ..Default::default()
        };
        let (a, _) = render(&scene, &backend, &general);
        let (b, _) = render(&scene, &backend, &WavefrontEngine::default());
        assert!(a == b, "{kind:?}: the specialised kernel's image differs");
        assert!(ImageStats::of(&b).mean() > 0.0, "{kind:?}: a black image");
    }
}

/// The kernels compiled for the CPU's widest instruction set (AVX-512 or AVX2, chosen
/// at run time) against the same kernels in baseline x86-64 code: nothing is fused or
/// reordered, so the images are the same bit for bit, for the general and the
/// specialised kernel, on both backends.
#[test]
fn the_dispatched_kernels_make_the_baseline_kernels_image() {
    eprintln!("kernels: {}", renderer::integrator::kernel_isa());
    // Diffuse only (the specialised kernel), then glossy and specular materials (the
    // general one), both through a thin lens.
    for file in ["CornellBox-Original.obj", "CornellBox-Glossy.obj"] {
        let mut scene = common::scene(&format!(
            r#"
            version = 1
            [render]
            resolution = [24, 16]
            spp = 4
            [camera]
            look_from = [0, 1, 6.8]
            look_at = [0, 1, 0]
            fov = 19.5
            lens_radius = 0.05
            focus_distance = 6.8
            [[shapes]]
            type = "mesh"
            file = "cornell-box/{file}"
            "#
        ));
        scene.settings.roulette_depth = 2;
        for kind in AccelKind::ALL {
            let backend = Backend::build(*kind, &scene.geometry, &BuildOptions::default(), 0)
                .expect("backend");
            let engine = |dispatch| WavefrontEngine {
                dispatch,
                ..Default::default()
            };
            let (a, _) = render(&scene, &backend, &engine(false));
            let (b, _) = render(&scene, &backend, &engine(true));
            assert!(
                a == b,
                "{file}, {kind:?}: the dispatched kernel's image differs"
            );
            assert!(
                ImageStats::of(&b).mean() > 0.0,
                "{file}, {kind:?}: a black image"
            );
        }
    }
}

/// The wavefront step's vertex numbers drawn across paths (structure of arrays,
/// `sampler::VertexBatch`) against the same numbers drawn per path, in the baseline and
/// the dispatched kernels, on both backends: the images must be identical bit for bit.
/// The scene has what makes lanes differ within one step: a moving sphere and a turning
/// bar (every path its own time), a mirror (no light sampling there), rays escaping, and
/// roulette from the second segment with a depth limit (paths ending at every step, so
/// the live list is compacted and each lane sits at its own vertex).
#[test]
fn the_vertex_numbers_drawn_across_paths_make_the_per_path_image() {
    let mut scene = common::scene(
        r#"
        version = 1
        [render]
        resolution = [24, 16]
        spp = 4
        max_depth = 7
        [camera]
        look_from = [0, 1.6, 5.5]
        look_at = [0, 1.0, 0]
        fov = 40
        shutter = [0, 1]
        [materials.floor]
        type = "diffuse"
        reflectance = [0.7, 0.7, 0.7]
        [materials.mirror]
        type = "mirror"
        [materials.lamp]
        type = "diffuse"
        reflectance = 0
        [[shapes]]
        type = "quad"
        corners = [[-3, 0, 3], [3, 0, 3], [3, 0, -3], [-3, 0, -3]]
        material = "floor"
        [[shapes]]
        type = "quad"
        corners = [[-3, 0, -2], [3, 0, -2], [3, 4, -2], [-3, 4, -2]]
        material = "mirror"
        [[shapes]]
        type = "sphere"
        center = [0, 0, 0]
        radius = 0.45
        material = "floor"
        motion = [{ translate = [-0.8, 0.45, 0.5] }, { translate = [0.8, 0.45, 0.5] }]
        [[shapes]]
        type = "sphere"
        center = [0, 0, 0]
        radius = 1
        material = "floor"
        motion = [
          { translate = [0.9, 1.5, 0], rotate = [0, 0, 1, 0], scale = [1.0, 0.15, 0.15] },
          { translate = [0.9, 1.5, 0], rotate = [0, 0, 1, 40], scale = [1.0, 0.15, 0.15] },
        ]
        [[shapes]]
        type = "quad"
        corners = [[-1, 3, -1], [1, 3, -1], [1, 3, 1], [-1, 3, 1]]
        material = "lamp"
        emission = [8, 8, 8]
        "#,
    );
    scene.settings.roulette_depth = 1;
    let spp = scene.settings.spp;
    for kind in AccelKind::ALL {
        let backend =
            Backend::build(*kind, &scene.geometry, &BuildOptions::default(), 0).expect("backend");
        // The multi-jittered sampler at a power-of-two count (its loop-free form) and at
        // another (its permutations walk).
        for ((sampler, count), dispatch) in [
            (SamplerKind::Independent, spp),
            (SamplerKind::Sobol, spp),
            (SamplerKind::Multijitter, 4),
            (SamplerKind::Multijitter, 3),
        ]
        .into_iter()
        .flat_map(|s| [(s, false), (s, true)])
        {
            scene.settings.sampler = sampler;
            scene.settings.spp = count;
            let engine = |vertex_numbers| WavefrontEngine {
                batch: 64,
                dispatch,
                vertex_numbers,
                ..Default::default()
            };
            let (a, _) = render(&scene, &backend, &engine(VertexNumbers::PerPath));
            let (b, _) = render(&scene, &backend, &engine(VertexNumbers::AcrossPaths));
            assert!(
                a == b,
                "{kind:?}, {sampler:?}, dispatch {dispatch}: the numbers drawn across paths \
                 change the image"
            );
            assert!(ImageStats::of(&b).mean() > 0.0, "{kind:?}: a black image");
        }
    }
}

/// The lane kernel (a step's shading across SIMD lanes, `integrator::LaneScene`) against
/// the per-path shading of the same kernel: the same estimator functions lane by lane,
/// so the same image bit for bit, with each integrator, in the baseline and the
/// dispatched instruction sets, with the vertex numbers drawn per path and across paths,
/// on both backends. Two scenes: the Cornell box (area light, flat triangles, rays
/// escaping past the open front) and two icosahedra with smooth shading normals on a
/// floor under the environment map, beside a small area light (both kinds of light
/// chosen at one vertex across lanes; escaped rays gathering the map; normals tilted up
/// to 37° from the faces, so that near silhouettes the viewer is often below the shading
/// surface and the two-sided BSDF mirrors both directions). Batches of 37 paths leave chunks part
/// full; roulette from the second segment and a depth limit end paths at every step; a
/// camera shutter gives every lane its own time. A third scene deforms: the killeroo
/// pair's two keys traced as deformation (`rigid_keys = false`: hit reconstruction at each
/// lane's time), with a lamp that shines only
/// for part of the shutter. A fourth mixes every BSDF the lanes model (diffuse, glossy on
/// an icosahedron, rough conductor, mirror, glass) with an instance translating over
/// three keys and a lamp moving rigidly (a light reached through an instance); the fifth
/// has textured parameters in every chunk kind, MIP-mapped through the ray cones the
/// lanes carry (a conductor whose roughness texture makes mirror points too), a bump map
/// and a normal map, and the same materials on a prototype's instances (one fixed, one
/// moving, turned and unevenly scaled: hits placed from object space; two translating
/// over three keys, one of them with rotations that differ only in the sign of a zero:
/// none, and 0° about −z);
/// the sixth is
/// the shipped cut-outs scene (a textured floor, a normal-mapped sphere and a glossy fence
/// with an alpha mask), at a resolution whose ray cones are narrow enough for the MIP
/// level to depend on the width the lanes carry. One more chooses among three lamps of
/// unequal power across the lanes (six fixed triangles, no environment).
#[test]
fn the_lane_kernel_makes_the_per_path_image() {
    use renderer::scene::IntegratorKind;
    let texts = [
        r#"
        version = 1
        [render]
        resolution = [24, 16]
        spp = 4
        max_depth = 6
        [camera]
        look_from = [0, 1, 5.5]
        look_at = [0, 1, 0]
        fov = 45
        shutter = [0, 1]
        [[shapes]]
        type = "mesh"
        file = "cornell-box/CornellBox-Original.obj"
        "#,
        r#"
        version = 1
        [render]
        resolution = [48, 32]
        spp = 4
        max_depth = 6
        [camera]
        look_from = [0, 1.4, 6]
        look_at = [0, 0.7, 0]
        fov = 40
        shutter = [0, 1]
        [environment]
        map = "envmaps/quarry_01_1k.hdr"
        rotate = -60
        [materials.grey]
        type = "diffuse"
        reflectance = 0.6
        [materials.lamp]
        type = "diffuse"
        reflectance = 0
        [[shapes]]
        type = "quad"
        corners = [[-6, 0, 6], [6, 0, 6], [6, 0, -6], [-6, 0, -6]]
        material = "grey"
        [[shapes]]
        type = "sphere"
        center = [-0.8, 0.7, 0]
        radius = 0.7
        material = "grey"
        subdivisions = 0
        [[shapes]]
        type = "sphere"
        center = [0.9, 0.5, 0.3]
        radius = 0.5
        material = "grey"
        subdivisions = 0
        [[shapes]]
        type = "quad"
        corners = [[-0.5, 2.5, -0.5], [0.5, 2.5, -0.5], [0.5, 2.5, 0.5], [-0.5, 2.5, 0.5]]
        material = "lamp"
        emission = [30, 30, 30]
        "#,
        r#"
        version = 1
        [render]
        resolution = [24, 16]
        spp = 4
        max_depth = 6
        [camera]
        look_from = [400, 20, 30]
        look_at = [0, 63, -110]
        up = [-0.33485227, -0.05166127, 0.94085337]
        fov = 39
        shutter = [0, 1]
        [materials.grey]
        type = "diffuse"
        reflectance = 0.6
        [materials.lamp]
        type = "diffuse"
        reflectance = 0
        [[shapes]]
        type = "mesh"
        keys = ["killeroo-moving/killeroo-moving_t0.obj", "killeroo-moving/killeroo-moving_t1.obj"]
        rigid_keys = false
        material = "grey"
        [[shapes]]
        type = "quad"
        corners = [[-400, -400, -140], [400, -400, -140], [400, 400, -140], [-400, 400, -140]]
        material = "grey"
        [[shapes]]
        type = "quad"
        corners = [[150, -60, 200], [250, -60, 200], [250, 60, 200], [150, 60, 200]]
        material = "lamp"
        emission = [4, 4, 4]
        two_sided = true
        time_range = [0.2, 0.7]
        "#,
        r#"
        version = 1
        [render]
        resolution = [32, 24]
        spp = 4
        max_depth = 6
        [camera]
        look_from = [0, 1.5, 5]
        look_at = [0, 0.6, 0]
        fov = 45
        shutter = [0, 1]
        [environment]
        radiance = [0.2, 0.25, 0.3]
        [materials.floor]
        type = "diffuse"
        reflectance = 0.6
        [materials.plastic]
        type = "glossy"
        diffuse = [0.5, 0.2, 0.1]
        specular = 0.04
        roughness = 0.2
        [materials.metal]
        type = "conductor"
        f0 = [0.95, 0.64, 0.54]
        roughness = 0.3
        [materials.mirror]
        type = "mirror"
        [materials.glass]
        type = "dielectric"
        eta = 1.5
        [materials.lamp]
        type = "diffuse"
        reflectance = 0
        [[shapes]]
        type = "quad"
        corners = [[-4, 0, 4], [4, 0, 4], [4, 0, -4], [-4, 0, -4]]
        material = "floor"
        [[shapes]]
        type = "quad"
        corners = [[-4, 0, -1.5], [4, 0, -1.5], [4, 3, -1.5], [-4, 3, -1.5]]
        material = "mirror"
        [[shapes]]
        type = "sphere"
        center = [-1.1, 0.5, 0]
        radius = 0.5
        subdivisions = 0
        material = "plastic"
        [[shapes]]
        type = "sphere"
        center = [0.1, 0.45, 0.5]
        radius = 0.45
        subdivisions = 1
        material = "metal"
        [[shapes]]
        type = "sphere"
        center = [1.2, 0.4, 0]
        radius = 0.4
        material = "glass"
        [[shapes]]
        type = "sphere"
        center = [0, 0, 0]
        radius = 0.3
        material = "plastic"
        motion = [{ translate = [-0.5, 1.6, 0.3] }, { translate = [0.0, 1.7, 0.3] }, { translate = [0.5, 1.6, 0.3] }]
        [[shapes]]
        type = "quad"
        corners = [[-0.5, 2.8, -0.5], [0.5, 2.8, -0.5], [0.5, 2.8, 0.5], [-0.5, 2.8, 0.5]]
        material = "lamp"
        emission = [20, 20, 20]
        [[shapes]]
        type = "quad"
        corners = [[-0.2, 0, -0.2], [0.2, 0, -0.2], [0.2, 0, 0.2], [-0.2, 0, 0.2]]
        material = "lamp"
        emission = [10, 8, 6]
        two_sided = true
        motion = [{ translate = [1.5, 2.2, 0.5] }, { translate = [1.8, 2.3, 0.5], rotate = [1, 0, 0, 30] }]
        "#,
        // Textured parameters in both chunk kinds (MIP-mapped: the cone's footprint), a
        // conductor whose roughness texture makes mirror points too, a bump map and a
        // tangent-space normal map; the same materials and glass on a prototype placed
        // twice, turned and stretched unevenly (its normals placed by the normal
        // matrix), once fixed and once moving.
        r#"
        version = 1
        [render]
        resolution = [32, 24]
        spp = 4
        max_depth = 6
        [camera]
        look_from = [0, 1.6, 4.5]
        look_at = [0, 0.6, 0]
        fov = 45
        shutter = [0, 1]
        [environment]
        radiance = [0.3, 0.3, 0.35]
        [materials.tiles]
        type = "diffuse"
        reflectance = { texture = "cut-outs/tiles.png" }
        bump_map = { texture = "cut-outs/tiles.png", scale = 0.02 }
        [materials.rough]
        type = "conductor"
        f0 = { texture = "cut-outs/tiles.png" }
        roughness = { texture = "cut-outs/tiles.png", channel = "g" }
        [materials.plastic]
        type = "glossy"
        diffuse = { texture = "cut-outs/tiles.png" }
        specular = 0.04
        roughness = 0.2
        normal_map = { texture = "cut-outs/bumps-normal.png" }
        [materials.mirror]
        type = "mirror"
        reflectance = { texture = "cut-outs/tiles.png" }
        [materials.glass]
        type = "dielectric"
        eta = 1.5
        [materials.lamp]
        type = "diffuse"
        reflectance = 0
        [prototypes.piece]
        shapes = [
          { type = "sphere", center = [0, 0, 0], radius = 0.3, material = "plastic" },
          { type = "sphere", center = [0.5, 0, 0], radius = 0.2, subdivisions = 1, material = "glass" },
          { type = "quad", corners = [[-0.3, -0.3, -0.4], [0.3, -0.3, -0.4], [0.3, 0.3, -0.4], [-0.3, 0.3, -0.4]], material = "rough" },
          { type = "quad", corners = [[-0.3, -0.4, -0.3], [0.3, -0.4, -0.3], [0.3, -0.4, 0.3], [-0.3, -0.4, 0.3]], material = "tiles" },
        ]
        [[shapes]]
        type = "instance"
        prototype = "piece"
        transform = { translate = [0.2, 1.5, 0.4], rotate = [0.3, 1, 0.2, 35], scale = [1.4, 0.8, 1.1] }
        [[shapes]]
        type = "instance"
        prototype = "piece"
        motion = [{ translate = [-1.4, 1.2, 0.8] }, { translate = [-1.0, 1.3, 0.8], rotate = [0, 1, 0, 60], scale = [1.2, 0.9, 1.0] }]
        [[shapes]]
        type = "instance"
        prototype = "piece"
        motion = [{ translate = [1.3, 0.6, -0.6], rotate = [0, 0, -1, 0] }, { translate = [1.5, 0.7, -0.6] }, { translate = [1.6, 0.6, -0.4], rotate = [0, 0, -1, 0] }]
        [[shapes]]
        type = "instance"
        prototype = "piece"
        motion = [{ translate = [-0.4, 1.9, -0.8] }, { translate = [0.0, 2.0, -0.8] }, { translate = [0.4, 1.9, -0.8] }]
        [[shapes]]
        type = "quad"
        corners = [[-3, 0, 3], [3, 0, 3], [3, 0, -3], [-3, 0, -3]]
        material = "tiles"
        [[shapes]]
        type = "quad"
        corners = [[-3, 0, -1.5], [3, 0, -1.5], [3, 2.5, -1.5], [-3, 2.5, -1.5]]
        material = "mirror"
        [[shapes]]
        type = "sphere"
        center = [-0.8, 0.5, 0.3]
        radius = 0.5
        material = "rough"
        [[shapes]]
        type = "sphere"
        center = [0.8, 0.5, 0.6]
        radius = 0.5
        material = "plastic"
        [[shapes]]
        type = "quad"
        corners = [[-0.6, 2.6, -0.6], [0.6, 2.6, -0.6], [0.6, 2.6, 0.6], [-0.6, 2.6, 0.6]]
        material = "lamp"
        emission = [15, 14, 12]
        "#,
        // Lights chosen by power in one loop across the lanes (at most 16 fixed triangles,
        // no environment): three lamps of unequal power, so that the alias table's aliases
        // are taken, one of them two-sided. The textured conductor has mirror points in the
        // reflective chunks; they sample no light, though no pixel would show it if they
        // did (their BSDF is zero towards a light point, so no shadow ray goes out).
        r#"
        version = 1
        [render]
        resolution = [32, 24]
        spp = 4
        max_depth = 6
        light_choice = "power"
        [camera]
        look_from = [0, 1.6, 4.5]
        look_at = [0, 0.6, 0]
        fov = 45
        [materials.floor]
        type = "diffuse"
        reflectance = 0.6
        [materials.rough]
        type = "conductor"
        f0 = { texture = "cut-outs/tiles.png" }
        roughness = { texture = "cut-outs/tiles.png", channel = "g" }
        [materials.plastic]
        type = "glossy"
        diffuse = [0.5, 0.2, 0.1]
        specular = 0.04
        roughness = 0.2
        [materials.mirror]
        type = "mirror"
        [materials.glass]
        type = "dielectric"
        eta = 1.5
        [materials.lamp]
        type = "diffuse"
        reflectance = 0
        [[shapes]]
        type = "quad"
        corners = [[-3, 0, 3], [3, 0, 3], [3, 0, -3], [-3, 0, -3]]
        material = "floor"
        [[shapes]]
        type = "quad"
        corners = [[-3, 0, -1.5], [3, 0, -1.5], [3, 2.5, -1.5], [-3, 2.5, -1.5]]
        material = "mirror"
        [[shapes]]
        type = "sphere"
        center = [-0.8, 0.5, 0.3]
        radius = 0.5
        material = "rough"
        [[shapes]]
        type = "sphere"
        center = [0.8, 0.5, 0.6]
        radius = 0.5
        material = "plastic"
        [[shapes]]
        type = "sphere"
        center = [0, 0.3, 1.2]
        radius = 0.3
        material = "glass"
        [[shapes]]
        type = "quad"
        corners = [[-0.6, 2.6, -0.6], [0.6, 2.6, -0.6], [0.6, 2.6, 0.6], [-0.6, 2.6, 0.6]]
        material = "lamp"
        emission = [15, 14, 12]
        [[shapes]]
        type = "quad"
        corners = [[1.5, 0.2, -1], [2.0, 0.2, -1], [2.0, 1.2, -0.8], [1.5, 1.2, -0.8]]
        material = "lamp"
        emission = [2, 4, 8]
        two_sided = true
        [[shapes]]
        type = "quad"
        corners = [[-2.2, 1.8, 0.5], [-2.0, 1.8, 0.5], [-2.0, 1.8, 0.3], [-2.2, 1.8, 0.3]]
        material = "lamp"
        emission = [60, 40, 20]
        "#,
    ];
    let mut scenes: Vec<_> = texts.iter().map(|t| common::scene(t)).collect();
    let mut cut_outs =
        renderer::scene::load_scene(&common::scenes_dir().join("cut-outs/cut-outs.toml"))
            .expect("cut-outs scene");
    (
        cut_outs.settings.width,
        cut_outs.settings.height,
        cut_outs.settings.spp,
    ) = (128, 96, 2);
    scenes.push(cut_outs);
    for (s, scene) in scenes.iter_mut().enumerate() {
        scene.settings.roulette_depth = 2;
        let spp = scene.settings.spp;
        assert!(
            spp.is_power_of_two(),
            "scene {s}: the loop-free case needs 2^k spp"
        );
        for kind in AccelKind::ALL {
            let backend = Backend::build(*kind, &scene.geometry, &BuildOptions::default(), 0)
                .expect("backend");
            // Each integrator once, MIS with every sampler (the numbers drawn across paths
            // too); the multi-jittered one at the scene's count (a power of two: its
            // loop-free form) and at 3 (its permutations walk).
            for (integrator, sampler, count) in [
                (IntegratorKind::Bsdf, SamplerKind::Independent, spp),
                (IntegratorKind::Nee, SamplerKind::Sobol, spp),
                (IntegratorKind::Mis, SamplerKind::Independent, spp),
                (IntegratorKind::Mis, SamplerKind::Sobol, spp),
                (IntegratorKind::Mis, SamplerKind::Multijitter, spp),
                (IntegratorKind::Mis, SamplerKind::Multijitter, 3),
            ] {
                scene.settings.integrator = integrator;
                scene.settings.sampler = sampler;
                scene.settings.spp = count;
                for (dispatch, numbers) in [
                    (false, VertexNumbers::PerPath),
                    (true, VertexNumbers::AcrossPaths),
                    (true, VertexNumbers::PerPath),
                ] {
                    let engine = |lanes: bool| WavefrontEngine {
                        batch: 37,
                        dispatch,
                        vertex_numbers: numbers,
                        lanes: if lanes {
                            LaneKernel::On
                        } else {
                            LaneKernel::Off
                        },
                        ..Default::default()
                    };
                    let (a, _) = render(scene, &backend, &engine(false));
                    let (b, _) = render(scene, &backend, &engine(true));
                    let (ma, mb) = (a.mean(), b.mean());
                    let first = ma.iter().zip(&mb).position(|(x, y)| x != y);
                    assert!(
                        a == b,
                        "scene {s}, {kind:?}, {integrator:?}, {sampler:?}, dispatch {dispatch}, \
                         {numbers:?}: the lane kernel's image differs (first at pixel {first:?}: {:?} \
                         against {:?})",
                        first.map(|i| ma[i]),
                        first.map(|i| mb[i]),
                    );
                    assert!(
                        ImageStats::of(&b).mean() > 0.0,
                        "scene {s}, {kind:?}: a black image"
                    );
                }
            }
        }
    }
}

/// On a large scene the wavefront engine (its lane kernel shading glossy materials,
/// packets of the CPU's width) makes the path engine's image bit for bit, at any thread
/// count: the LBNL conference room (331 179 triangles, glossy materials; in ../shared,
/// skipped when absent) at its 320×240, 16 spp. Small scenes did not show it, but here
/// Embree 3.13.5's coherent packet traversal, once used for camera rays, answered
/// differently from run to run (1 to 13 pixels of 76 800 changed between two renders).
#[test]
fn the_wavefront_engine_makes_the_path_engines_image_on_the_conference_room() {
    use common::{render_threads, AccelKind, EngineKind};
    let obj = common::scenes_dir().join("../../shared/scenes/conference/conference.obj");
    if !obj.is_file() {
        eprintln!("skipping: {} is not present", obj.display());
        return;
    }
    let file = common::scenes_dir().join("shared/conference-lights.toml");
    let mut scene = renderer::scene::load_scene(&file).expect("the conference room");
    scene.settings.spp = 16;
    let (path, _) = render_threads(&scene, EngineKind::Path, AccelKind::Embree, 2);
    for threads in [1, 2] {
        let (wavefront, _) =
            render_threads(&scene, EngineKind::Wavefront, AccelKind::Embree, threads);
        let (a, b) = (path.mean(), wavefront.mean());
        let differ: Vec<usize> = (0..a.len()).filter(|&i| a[i] != b[i]).collect();
        assert!(
            differ.is_empty(),
            "{threads} thread(s): {} of {} pixels differ from the path engine's, the first {:?}",
            differ.len(),
            a.len(),
            differ.first().map(|&i| (i, a[i], b[i])),
        );
    }
}
