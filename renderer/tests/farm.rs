//! Pieces of a render merge to the one-run image bit for bit; a render resumed from a
//! checkpoint is the uninterrupted render; piece files round-trip exactly; merges refuse
//! mixed and overlapping pieces and find missing samples. Both engines, both backends.

use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions};
use renderer::engine::Tile;
use renderer::farm::{merge, read_piece, write_piece, FarmError, JobIdentity, Piece};
use renderer::film::Film;
use renderer::render::{render_job, EngineKind, RenderControl, RenderJob};
use renderer::sampler::SamplerKind;
use renderer::scene::{builtin_cornell_box, Scene};
use std::path::PathBuf;

const W: u32 = 24;
const H: u32 = 20;
const SPP: u32 = 7;

fn scene() -> Scene {
    let mut s = builtin_cornell_box().unwrap();
    s.set_resolution(W, H);
    s.settings.spp = SPP;
    s
}

/// Renders jobs (each continuing its film) on one backend with one engine.
struct Jobs<'a> {
    scene: &'a Scene,
    engine: EngineKind,
    jobs: Vec<(RenderJob, Film)>,
}

impl AccelTask for Jobs<'_> {
    type Output = Vec<Film>;
    fn run<A: Accel>(self, accel: &A) -> Vec<Film> {
        self.jobs
            .into_iter()
            .map(|(job, film)| {
                render_job(
                    self.scene,
                    accel,
                    self.engine,
                    &RenderControl::default(),
                    &job,
                    film,
                )
                .0
            })
            .collect()
    }
}

fn render(
    scene: &Scene,
    accel: AccelKind,
    engine: EngineKind,
    jobs: Vec<(RenderJob, Film)>,
) -> Vec<Film> {
    let backend = Backend::build(accel, &scene.geometry, &BuildOptions::default(), 0).unwrap();
    backend.run(Jobs {
        scene,
        engine,
        jobs,
    })
}

fn empty(job: &RenderJob) -> Film {
    Film::piece(W, H, job.samples.start, job.window)
}

fn job(samples: std::ops::Range<u32>, window: Tile) -> RenderJob {
    RenderJob { samples, window }
}

fn identity(scene: &Scene) -> JobIdentity {
    JobIdentity::of(scene, 0).unwrap()
}

fn piece(scene: &Scene, film: Film, job: RenderJob) -> Piece {
    Piece {
        film,
        identity: identity(scene),
        job,
    }
}

fn bits(v: &[renderer::math::Rgb]) -> Vec<[u32; 3]> {
    v.iter()
        .map(|c| [c.x.to_bits(), c.y.to_bits(), c.z.to_bits()])
        .collect()
}

/// Sample ranges and crop windows (not on the tile grid) that cover 0..SPP of every pixel
/// once merge to the one-run mean bit for bit, on both backends and both engines; and the
/// engines agree with each other bit for bit too.
#[test]
fn pieces_merge_to_the_one_run_image_bit_for_bit() {
    let full = Tile::full(W, H);
    let left = Tile {
        x0: 0,
        y0: 0,
        x1: 9,
        y1: H,
    };
    let right = Tile {
        x0: 9,
        y0: 0,
        x1: W,
        y1: H,
    };
    let jobs = [
        job(0..2, full),
        job(2..5, left),
        job(2..3, right),
        job(3..5, right),
        job(5..SPP, full),
    ];
    // The multi-jittered sampler too: its pattern is the whole render's, in every piece.
    for sampler in [SamplerKind::Sobol, SamplerKind::Multijitter] {
        let mut scene = scene();
        scene.settings.sampler = sampler;
        let mut means = Vec::new();
        for accel in [AccelKind::Embree, AccelKind::Bvh] {
            for engine in [EngineKind::Path, EngineKind::Wavefront] {
                let whole = job(0..SPP, full);
                let one = render(&scene, accel, engine, vec![(whole.clone(), empty(&whole))]);
                let films = render(
                    &scene,
                    accel,
                    engine,
                    jobs.iter().map(|j| (j.clone(), empty(j))).collect(),
                );
                // Pieces merged in an order other than their sample order.
                let pieces: Vec<(PathBuf, Piece)> = films
                    .into_iter()
                    .zip(&jobs)
                    .rev()
                    .enumerate()
                    .map(|(i, (f, j))| {
                        (PathBuf::from(format!("p{i}")), piece(&scene, f, j.clone()))
                    })
                    .collect();
                let merged = merge(&pieces).unwrap();
                assert!(merged.gaps.is_empty(), "{:?}", merged.gaps);
                assert_eq!(merged.spp_range(), (SPP, SPP));
                assert_eq!(merged.sum, one[0].sums(), "{accel} {engine}: sums");
                assert_eq!(
                    bits(&merged.mean()),
                    bits(&one[0].mean()),
                    "{accel} {engine}: mean"
                );
                means.push((accel, bits(&one[0].mean())));
            }
        }
        // Per backend, the path and wavefront engines give the same image bit for bit.
        assert_eq!(means[0].1, means[1].1, "engines differ on embree");
        assert_eq!(means[2].1, means[3].1, "engines differ on bvh");
    }
}

/// A render stopped after some passes and resumed from its checkpoint (written to a file
/// and read back) gives the uninterrupted film bit for bit: sums and sums of squares.
#[test]
fn resumed_render_equals_the_uninterrupted_one() {
    let scene = scene();
    let dir = tempfile::tempdir().unwrap();
    let window = Tile {
        x0: 3,
        y0: 2,
        x1: 21,
        y1: 17,
    };
    for accel in [AccelKind::Embree, AccelKind::Bvh] {
        for engine in [EngineKind::Path, EngineKind::Wavefront] {
            let whole = job(1..SPP, window);
            let one = render(&scene, accel, engine, vec![(whole.clone(), empty(&whole))]).remove(0);
            // The first three samples, written as a checkpoint of the whole job.
            let part = job(1..4, window);
            let first = render(&scene, accel, engine, vec![(part.clone(), empty(&part))]).remove(0);
            let path = dir.path().join("c.checkpoint.exr");
            write_piece(&path, &first, &identity(&scene), &whole, &vec![]).unwrap();
            let back = renderer::farm::checkpoint::resume(&path, &identity(&scene), &whole)
                .unwrap()
                .expect("the checkpoint exists");
            assert_eq!(back, first, "checkpoint round trip");
            let resumed = render(&scene, accel, engine, vec![(whole.clone(), back)]).remove(0);
            assert_eq!(resumed, one, "{accel} {engine}");
        }
    }
}

/// A piece written and read back is the same film, job and identity.
#[test]
fn piece_files_round_trip_exactly() {
    let scene = scene();
    let dir = tempfile::tempdir().unwrap();
    let j = job(
        2..6,
        Tile {
            x0: 5,
            y0: 0,
            x1: 24,
            y1: 11,
        },
    );
    let film = render(
        &scene,
        AccelKind::Embree,
        EngineKind::Path,
        vec![(j.clone(), empty(&j))],
    )
    .remove(0);
    let path = dir.path().join("p.exr");
    write_piece(
        &path,
        &film,
        &identity(&scene),
        &j,
        &vec![("scene".into(), "x".into())],
    )
    .unwrap();
    let p = read_piece(&path).unwrap();
    assert_eq!(p.film, film);
    assert_eq!(p.job, j);
    assert_eq!(p.identity, identity(&scene));
    assert!(p.is_complete());
}

/// Merges refuse pieces of other settings or frames and overlapping pieces, and report
/// the missing samples and pixels.
#[test]
fn merge_refuses_mixed_and_overlapping_pieces_and_finds_gaps() {
    let scene = scene();
    let full = Tile::full(W, H);
    let top = Tile {
        x0: 0,
        y0: 0,
        x1: W,
        y1: 10,
    };
    let p = |samples: std::ops::Range<u32>, window: Tile| {
        let j = job(samples, window);
        piece(&scene, empty(&j), j)
    };
    // Films with no samples rendered still hold their range for the merge's checks.
    let held = |samples: std::ops::Range<u32>, window: Tile| {
        let j = job(samples.clone(), window);
        let f = render(
            &scene,
            AccelKind::Bvh,
            EngineKind::Path,
            vec![(j.clone(), empty(&j))],
        )
        .remove(0);
        piece(&scene, f, j)
    };
    let a = held(0..3, full);
    let b = held(3..SPP, top);
    let merged = merge(&[("a".into(), a.clone()), ("b".into(), b.clone())]).unwrap();
    assert_eq!(merged.gaps.len(), 1, "{:?}", merged.gaps);
    assert_eq!(
        merged.gaps[0].pixels,
        Tile {
            x0: 0,
            y0: 10,
            x1: W,
            y1: H
        }
    );
    assert_eq!(merged.gaps[0].samples, vec![3..SPP]);
    assert_eq!(merged.spp_range(), (3, SPP));

    let mut other = b.clone();
    other.identity.settings.push_str(" seed=1");
    match merge(&[("a".into(), a.clone()), ("b".into(), other)]) {
        Err(FarmError::Mismatch {
            what: "settings", ..
        }) => {}
        r => panic!("mixed settings were merged: {r:?}"),
    }
    let mut frame = b.clone();
    frame.identity.frame = 1;
    assert!(matches!(
        merge(&[("a".into(), a.clone()), ("f".into(), frame)]),
        Err(FarmError::Mismatch { what: "frame", .. })
    ));
    let c = held(
        2..4,
        Tile {
            x0: 4,
            y0: 8,
            x1: 6,
            y1: 12,
        },
    );
    match merge(&[("a".into(), a.clone()), ("b".into(), b), ("c".into(), c)]) {
        Err(FarmError::Overlap {
            pixels, samples, ..
        }) => {
            assert_eq!(samples, 2..3);
            assert_eq!(
                pixels,
                Tile {
                    x0: 4,
                    y0: 8,
                    x1: 6,
                    y1: 12
                }
            );
        }
        r => panic!("overlapping pieces were merged: {r:?}"),
    }
    // Disjoint windows with the same samples do not overlap.
    let l = p(
        0..SPP,
        Tile {
            x0: 0,
            y0: 0,
            x1: 5,
            y1: H,
        },
    );
    let r = p(
        0..SPP,
        Tile {
            x0: 5,
            y0: 0,
            x1: W,
            y1: H,
        },
    );
    assert!(merge(&[("l".into(), l), ("r".into(), r)]).is_ok());
}

/// A piece's identity covers the scene's textures and its environment map: rewriting a
/// file with the same bytes keeps the identity, changing one texel of a texture (or one
/// pixel of the map) changes the scene content hash, so pieces of the two renders are
/// never merged; and the texture filter is part of the settings.
#[test]
fn job_identity_covers_textures_and_the_environment_map() {
    let dir = tempfile::tempdir().unwrap();
    let tex = dir.path().join("wood.png");
    let map = dir.path().join("sky.exr");
    let write_tex = |v: u8| {
        image::RgbImage::from_fn(4, 3, |x, y| {
            image::Rgb(if (x, y) == (2, 1) {
                [v, 10, 20]
            } else {
                [90, 80, 70]
            })
        })
        .save(&tex)
        .unwrap()
    };
    let write_map = |v: f32| {
        exr::prelude::write_rgb_file(&map, 8, 4, |x, y| {
            if (x, y) == (5, 2) {
                (v, 1.0, 1.0)
            } else {
                (0.5, 0.6, 0.7)
            }
        })
        .unwrap()
    };
    let file = dir.path().join("scene.toml");
    let write_scene = |filter: &str| {
        std::fs::write(
            &file,
            format!(
                r#"
                version = 1
                [render]
                resolution = [8, 8]
                texture_filter = "{filter}"
                [camera]
                look_from = [0, 0, 3]
                look_at = [0, 0, 0]
                [environment]
                map = "sky.exr"
                [materials.wood]
                type = "diffuse"
                reflectance = {{ texture = "wood.png" }}
                [[shapes]]
                type = "quad"
                corners = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
                material = "wood"
                "#
            ),
        )
        .unwrap()
    };
    let id = || identity(&renderer::scene::load_scene(&file).unwrap_or_else(|e| panic!("{e}")));
    write_tex(200);
    write_map(2.0);
    write_scene("bilinear");
    let base = id();
    // The same bytes again: the same identity.
    write_tex(200);
    write_map(2.0);
    assert_eq!(id().difference(&base), None);
    // One texel of the texture.
    write_tex(201);
    let changed = id();
    assert_eq!(
        changed.difference(&base).map(|d| d.0),
        Some("scene content hash"),
        "a texture's bytes must change the identity"
    );
    write_tex(200);
    assert_eq!(id().difference(&base), None);
    // One pixel of the environment map.
    write_map(2.5);
    assert_eq!(
        id().difference(&base).map(|d| d.0),
        Some("scene content hash"),
        "the environment map's bytes must change the identity"
    );
    write_map(2.0);
    assert_eq!(id().difference(&base), None);
    // The texture filter changes the samples: a setting (the scene text changes too).
    write_scene("mip");
    let mip = id();
    assert_ne!(mip.settings, base.settings);
    assert!(
        mip.settings.contains("texture_filter=mip"),
        "{}",
        mip.settings
    );
}
