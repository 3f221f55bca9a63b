//! Operations on a shape's parts before they become meshes: splitting off static
//! triangles, baking transforms, dropping broken triangles, orienting windings.

use super::Part;
use crate::motion::Trs;
use glam::Vec3;
use std::collections::HashMap;

/// Splits a part into its static triangles (identical in every key: one key) and its moving
/// ones (every key). Also applies `flip` (reverse orientation).
pub(super) fn split_static(mut part: Part, flip: bool) -> Vec<Part> {
    if flip {
        for t in &mut part.indices {
            t.swap(1, 2);
        }
        if let Some(n) = &mut part.normals {
            n.iter_mut().flatten().for_each(|v| *v = -*v);
        }
    }
    if part.keys.len() < 2 {
        return vec![part];
    }
    let vertex_static: Vec<bool> = (0..part.keys[0].len())
        .map(|v| part.keys.iter().all(|k| k[v] == part.keys[0][v]))
        .collect();
    let (stat, moving): (Vec<[u32; 3]>, Vec<[u32; 3]>) = part
        .indices
        .iter()
        .partition(|t| t.iter().all(|&i| vertex_static[i as usize]));
    if moving.is_empty() {
        part.keys.truncate(1);
        if let Some(n) = &mut part.normals {
            n.truncate(1);
        }
        return vec![part];
    }
    if stat.is_empty() {
        return vec![part];
    }
    let sub = |tris: Vec<[u32; 3]>, nkeys: usize, suffix: &str| -> Part {
        let mut remap = HashMap::new();
        let mut order = Vec::new();
        let indices = tris
            .iter()
            .map(|t| {
                t.map(|i| {
                    *remap.entry(i).or_insert_with(|| {
                        order.push(i as usize);
                        order.len() as u32 - 1
                    })
                })
            })
            .collect();
        let pick = |k: &Vec<Vec3>| order.iter().map(|&i| k[i]).collect::<Vec<_>>();
        Part {
            name: format!("{}{suffix}", part.name),
            keys: part.keys.iter().take(nkeys).map(pick).collect(),
            normals: part
                .normals
                .as_ref()
                .map(|n| n.iter().take(nkeys).map(pick).collect()),
            uvs: part
                .uvs
                .as_ref()
                .map(|uv| order.iter().map(|&i| uv[i]).collect()),
            indices,
            material: part.material,
            emission: part.emission,
        }
    };
    let n = part.keys.len();
    vec![sub(stat, 1, " (static part)"), sub(moving, n, "")]
}

/// Drops triangles with a non-finite vertex in any key, or zero area in every key; returns
/// the counts.
pub(super) fn clean(part: &mut Part) -> (usize, usize) {
    let (mut non_finite, mut degenerate) = (0, 0);
    let keys = &part.keys;
    part.indices.retain(|t| {
        if keys
            .iter()
            .any(|k| t.iter().any(|&i| !k[i as usize].is_finite()))
        {
            non_finite += 1;
            return false;
        }
        let zero = keys.iter().all(|k| {
            let [a, b, c] = t.map(|i| k[i as usize]);
            (b - a).cross(c - a).length_squared() == 0.0
        });
        if zero {
            degenerate += 1;
        }
        !zero
    });
    if let Some(normals) = &mut part.normals {
        // Non-finite normals are replaced by "none" (the geometric normal is used).
        normals.iter_mut().flatten().for_each(|n| {
            if !n.is_finite() {
                *n = Vec3::ZERO;
            }
        });
    }
    (non_finite, degenerate)
}

/// Makes each triangle's winding agree with its vertex normals (so the winding alone
/// defines the front side, for shading and one-sided emission alike).
pub(super) fn orient_to_normals(part: &mut Part) {
    let Some(normals) = &part.normals else { return };
    let (k0, n0) = (&part.keys[0], &normals[0]);
    for t in &mut part.indices {
        let [a, b, c] = t.map(|i| k0[i as usize]);
        let face = (b - a).cross(c - a);
        let avg = n0[t[0] as usize] + n0[t[1] as usize] + n0[t[2] as usize];
        if face.dot(avg) < 0.0 {
            t.swap(1, 2);
        }
    }
}

/// Applies a fixed transform to positions and normals.
pub(super) fn bake(part: &mut Part, t: &Trs) {
    let m = t.matrix();
    part.keys
        .iter_mut()
        .flatten()
        .for_each(|p| *p = m.transform_point3(*p));
    let nm = m.matrix3.inverse().transpose();
    if let Some(n) = &mut part.normals {
        n.iter_mut()
            .flatten()
            .for_each(|v| *v = Vec3::from(nm * glam::Vec3A::from(*v)).normalize_or_zero());
    }
    if m.matrix3.determinant() < 0.0 {
        // A mirroring transform flips the winding: keep the front side.
        for t in &mut part.indices {
            t.swap(1, 2);
        }
    }
}
