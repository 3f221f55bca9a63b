//! Texture coordinates from OBJ `vt` and PLY `u v` / `s t` / `texture_u texture_v`,
//! interpolated at hits on both backends, with ∂p/∂u and ∂p/∂v.

use crate::common;

use glam::Vec3;
use renderer::accel::backend::{AccelKind, AccelTask, Backend};
use renderer::accel::{Accel, BuildOptions};
use renderer::geometry::Ray;
use renderer::interaction::Interaction;
use renderer::scene::{load_scene_str, Scene};

/// Reconstructs the hit of `ray` on whichever backend runs it.
struct HitAt<'a> {
    scene: &'a Scene,
    ray: Ray,
}

impl AccelTask for HitAt<'_> {
    type Output = Option<Interaction>;
    fn run<A: Accel>(self, accel: &A) -> Option<Interaction> {
        let hit = accel.intersect(&self.ray, f32::INFINITY)?;
        Some(self.scene.interaction(&self.ray, &hit))
    }
}

/// A unit square in z = 0 whose texture coordinates are `uv = (2x, 3y)`, in each file
/// format; rays from above at many points must find those coordinates.
#[test]
fn uvs_are_interpolated_at_hits_from_obj_and_ply() {
    let dir = tempfile::tempdir().unwrap();
    let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 2 0\nvt 2 3\nvt 0 3\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";
    std::fs::write(dir.path().join("square.obj"), obj).unwrap();
    for (name, u, v) in [
        ("uv", "u", "v"),
        ("st", "s", "t"),
        ("tex", "texture_u", "texture_v"),
    ] {
        let ply = format!(
            "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
             property float {u}\nproperty float {v}\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n\
             0 0 0 0 0\n1 0 0 2 0\n1 1 0 2 3\n0 1 0 0 3\n3 0 1 2\n3 0 2 3\n"
        );
        std::fs::write(dir.path().join(format!("square-{name}.ply")), ply).unwrap();
    }
    for file in [
        "square.obj",
        "square-uv.ply",
        "square-st.ply",
        "square-tex.ply",
    ] {
        let scene = load_scene_str(
            &format!(
                "version = 1\n[camera]\nlook_from = [0.5, 0.5, 3]\nlook_at = [0.5, 0.5, 0]\n\
                 [[shapes]]\ntype = \"mesh\"\nfile = \"{file}\"\n"
            ),
            &dir.path().join("scene.toml"),
        )
        .unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(scene.shading[0].uvs.is_some(), "{file}: no uvs read");
        for &kind in AccelKind::ALL {
            let backend =
                Backend::build(kind, &scene.geometry, &BuildOptions::default(), 0).unwrap();
            for i in 1..10 {
                for j in 1..10 {
                    let (x, y) = (i as f32 / 10.0 + 0.013, j as f32 / 10.0 - 0.007);
                    let ray = Ray::new(Vec3::new(x, y, 2.0), -Vec3::Z, 0.5);
                    let it = backend
                        .run(HitAt { scene: &scene, ray })
                        .unwrap_or_else(|| panic!("{file} on {kind}: ({x}, {y}) missed"));
                    let want = glam::Vec2::new(2.0 * x, 3.0 * y);
                    assert!(
                        (it.uv - want).abs().max_element() < 1e-5,
                        "{file} on {kind}: uv {:?} at ({x}, {y}), expected {want:?}",
                        it.uv
                    );
                    assert!(
                        (it.dpdu - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-5,
                        "{file}: dpdu {:?}",
                        it.dpdu
                    );
                    assert!(
                        (it.dpdv - Vec3::new(0.0, 1.0 / 3.0, 0.0)).length() < 1e-5,
                        "{file}: dpdv {:?}",
                        it.dpdv
                    );
                    assert_eq!(it.time, 0.5);
                }
            }
        }
    }
}

/// A mesh without texture coordinates gets pbrt's default per-triangle ones, and no
/// derivatives. (Quads have coordinates, (0,0) to (1,1) over their corners: they are
/// taken away here to stand for a mesh file without any.)
#[test]
fn meshes_without_uvs_get_the_default_coordinates() {
    let mut scene = common::scene(
        "version = 1\n[camera]\nlook_from = [0, 0, 3]\nlook_at = [0, 0, 0]\n\
         [[shapes]]\ntype = \"quad\"\ncorners = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]\n",
    );
    let quad_uvs = scene.shading[0]
        .uvs
        .take()
        .expect("quads have texture coordinates");
    assert_eq!(quad_uvs[2], glam::Vec2::ONE);
    let backend =
        Backend::build(AccelKind::Bvh, &scene.geometry, &BuildOptions::default(), 0).unwrap();
    let ray = Ray::new(Vec3::new(0.3, -0.2, 2.0), -Vec3::Z, 0.0);
    let it = backend.run(HitAt { scene: &scene, ray }).unwrap();
    assert!(
        it.uv.min_element() >= 0.0 && it.uv.max_element() <= 1.0,
        "{:?}",
        it.uv
    );
    assert_eq!((it.dpdu, it.dpdv), (Vec3::ZERO, Vec3::ZERO));
}
