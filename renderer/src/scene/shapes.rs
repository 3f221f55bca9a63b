//! Built-in shapes, generated as triangle meshes so every backend sees only triangles.

use glam::{Vec2, Vec3};

/// Positions, per-vertex normals (if smooth), texture coordinates and triangles.
pub struct Generated {
    pub positions: Vec<Vec3>,
    pub normals: Option<Vec<Vec3>>,
    pub uvs: Vec<Vec2>,
    pub indices: Vec<[u32; 3]>,
}

/// A quad from four corners in order: triangles (0,1,2) and (0,2,3); the front side is
/// the one from which the corners run counter-clockwise. Texture coordinates run
/// (0,0), (1,0), (1,1), (0,1) over the corners.
pub fn quad(corners: [Vec3; 4]) -> Generated {
    Generated {
        positions: corners.to_vec(),
        normals: None,
        uvs: vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
        ],
        indices: vec![[0, 1, 2], [0, 2, 3]],
    }
}

/// An icosphere: an icosahedron subdivided `level` times (20·4^level triangles), with
/// outward normals and counter-clockwise (outward-facing) winding. Texture coordinates are
/// latitude-longitude (u around +y from +x, v from the south pole up); triangles across
/// the seam where u wraps interpolate across the whole map, as shared vertices must.
pub fn icosphere(center: Vec3, radius: f32, level: u32) -> Generated {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut verts: Vec<Vec3> = [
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
    ]
    .iter()
    .map(|v| Vec3::from(*v).normalize())
    .collect();
    let mut faces: Vec<[u32; 3]> = vec![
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
    for _ in 0..level {
        let mut midpoints = std::collections::HashMap::new();
        let mut mid = |a: u32, b: u32, verts: &mut Vec<Vec3>| -> u32 {
            *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                verts.push(((verts[a as usize] + verts[b as usize]) * 0.5).normalize());
                verts.len() as u32 - 1
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let ab = mid(a, b, &mut verts);
            let bc = mid(b, c, &mut verts);
            let ca = mid(c, a, &mut verts);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    let uvs = verts
        .iter()
        .map(|n| {
            let u = 0.5 + n.z.atan2(n.x) / std::f32::consts::TAU;
            let v = 0.5 + n.y.clamp(-1.0, 1.0).asin() / std::f32::consts::PI;
            Vec2::new(u, v)
        })
        .collect();
    Generated {
        positions: verts.iter().map(|&n| center + radius * n).collect(),
        normals: Some(verts),
        uvs,
        indices: faces,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn icosphere_faces_outwards_and_is_closed() {
        let s = icosphere(Vec3::new(1.0, 2.0, 3.0), 2.0, 2);
        assert_eq!(s.indices.len(), 320);
        for t in &s.indices {
            let [a, b, c] = t.map(|i| s.positions[i as usize]);
            let n = (b - a).cross(c - a);
            assert!(n.dot((a + b + c) / 3.0 - Vec3::new(1.0, 2.0, 3.0)) > 0.0);
        }
        // Closed: every edge is shared by exactly two triangles.
        let mut edges = std::collections::HashMap::new();
        for t in &s.indices {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        assert!(edges.values().all(|&c| c == 2));
    }
}
