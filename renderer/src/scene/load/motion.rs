//! Placement and motion: fixed transforms (baked), rigid motion keys (instances), time
//! ranges, and key shapes resampled onto equally spaced time steps.

use super::parts::{bake, clean, orient_to_normals, split_static};
use super::{Builder, Part, MAX_TIME_STEPS};
use crate::alpha::AlphaMask;
use crate::geometry::TriangleMesh;
use crate::motion::Trs;
use crate::scene::desc::{self, ShapeDesc, TransformDesc};
use crate::scene::error::SceneError;
use crate::scene::MeshShading;
use glam::{Quat, Vec3};
use std::sync::Arc;
use toml::Spanned;

/// Where a shape's pieces go.
enum Placement {
    /// A `transform`, baked into the vertices before cleaning.
    Fixed(Trs),
    /// A `motion` whose keys are all equal: baked after cleaning and orienting (the order
    /// the images were made with; both orders agree but for float rounding).
    StillMotion(Trs),
    /// An instance with rigid motion keys.
    Moving(Vec<Trs>),
}

impl Builder<'_> {
    /// Places parts in the scene: bakes a fixed transform, or makes an instance for a rigid
    /// motion; applies the time range; splits static triangles off deforming parts.
    pub(super) fn place(&mut self, s: &ShapeDesc, parts: Vec<Part>) -> Result<(), SceneError> {
        let fixed = match &s.transform {
            Some(t) => Some(self.trs(t)?),
            None => None,
        };
        let motion = self.motion_keys(s, fixed.is_some())?;
        let time_range = self.time_interval(&s.time_range, "time_range must be [start, end]")?;
        if time_range != (0.0, 1.0) {
            self.features.insert("geometry time range".into());
        }
        // A motion whose keys are all equal is a fixed transform: no instance.
        let placement = match motion {
            Some(keys) if keys.windows(2).any(|w| w[0] != w[1]) => {
                self.features.insert("rigid motion blur".into());
                Placement::Moving(keys)
            }
            Some(keys) => Placement::StillMotion(keys[0]),
            None => Placement::Fixed(fixed.unwrap_or(Trs::IDENTITY)),
        };
        if let Some(proto) = &self.in_prototype {
            if let (Placement::Moving(_), Some(m)) = (&placement, &s.motion) {
                return Err(self.err(
                    m.span(),
                    format!("prototype `{proto}`: a shape of a prototype cannot move rigidly; give the `motion` to its instances"),
                ));
            }
            if parts.iter().any(|p| p.emission.is_some()) {
                // Why refused: each instance would be its own area light, which the light
                // list (one entry per emissive triangle) and its pdfs do not model.
                return Err(self.err(
                    s.kind.span(),
                    format!("prototype `{proto}`: a shape of a prototype cannot emit light (`emission` or an MTL `Ke`); place emitters as top-level shapes"),
                ));
            }
        }
        for part in parts {
            for piece in split_static(part, s.flip_normals) {
                self.add_piece(s, piece, &placement, time_range);
            }
        }
        Ok(())
    }

    /// The validated `motion` keys of a shape (`has_transform`: it also gives a
    /// `transform`, which excludes them).
    pub(super) fn motion_keys(
        &self,
        s: &ShapeDesc,
        has_transform: bool,
    ) -> Result<Option<Vec<Trs>>, SceneError> {
        let Some(m) = &s.motion else { return Ok(None) };
        if m.get_ref().is_empty() {
            return Err(self.err(m.span(), "`motion` needs at least one transform"));
        }
        if m.get_ref().len() > MAX_TIME_STEPS {
            return Err(self.err(m.span(), format!("at most {MAX_TIME_STEPS} motion keys")));
        }
        if has_transform {
            return Err(self.err(m.span(), "give either `transform` or `motion`, not both"));
        }
        m.get_ref()
            .iter()
            .map(|t| self.trs(t))
            .collect::<Result<Vec<_>, _>>()
            .map(Some)
    }

    /// Cleans, places and adds one piece of a shape as a mesh.
    fn add_piece(
        &mut self,
        s: &ShapeDesc,
        mut piece: Part,
        placement: &Placement,
        time_range: (f32, f32),
    ) {
        if let Placement::Fixed(t) = placement {
            if *t != Trs::IDENTITY {
                bake(&mut piece, t);
            }
        }
        let (non_finite, degenerate) = clean(&mut piece);
        if non_finite + degenerate > 0 {
            self.warnings.push(format!(
                "{}: skipped {non_finite} triangle(s) with NaN/Inf coordinates and {degenerate} zero-area triangle(s)",
                piece.name
            ));
        }
        if piece.indices.is_empty() {
            return;
        }
        orient_to_normals(&mut piece);
        let mesh = self.geometry.meshes.len() as u32;
        // Key shapes that only translate: a static mesh under a moving transform, which
        // Embree traverses faster than a deforming one (README, "Motion blur"). Not within
        // a time range (an instance's keys span the whole shutter), and not for emitters:
        // a moving instance can be a light, but emitters' light sampling was not measured
        // or checked in that form.
        let rigid = match placement {
            Placement::Fixed(_)
                if s.rigid_keys.as_ref().is_none_or(|r| *r.get_ref())
                    && self.in_prototype.is_none()
                    && piece.emission.is_none()
                    && time_range == (0.0, 1.0) =>
            {
                rigid_translation(&piece)
            }
            _ => None,
        };
        let rigid_instance = rigid.map(|keys| {
            piece.keys.truncate(1);
            if let Some(n) = &mut piece.normals {
                n.truncate(1);
            }
            self.features.insert("rigid motion blur".into());
            self.features
                .insert("key shapes that only translate traced as moving instances".into());
            self.geometry.instance_mesh(mesh, keys)
        });
        if rigid_instance.is_none() && piece.keys.len() > 1 {
            self.features.insert("deformation motion blur".into());
        }
        let instance = match placement {
            _ if rigid_instance.is_some() => rigid_instance,
            Placement::Moving(keys) => Some(self.geometry.instance_mesh(mesh, keys.clone())),
            Placement::StillMotion(t) => {
                if *t != Trs::IDENTITY {
                    bake(&mut piece, t);
                }
                None
            }
            Placement::Fixed(_) => None,
        };
        // The cut-out, tested in traversal (uvs do not move: one set serves every key).
        let alpha = self.surface_maps[piece.material as usize]
            .alpha
            .clone()
            .map(|a| {
                Arc::new(AlphaMask::new(
                    mesh,
                    &piece.indices,
                    piece.uvs.as_deref(),
                    a,
                ))
            });
        if alpha.is_some() && piece.emission.is_some() {
            self.warnings.push(format!(
                "{}: an emitter with an alpha cut-out: its holes block no light, but light sampling still picks points in them",
                piece.name
            ));
        }
        self.geometry.meshes.push(TriangleMesh {
            indices: piece.indices,
            keys: piece.keys,
            time_range,
            alpha,
        });
        self.shading.push(MeshShading {
            name: piece.name,
            material: piece.material,
            normals: piece.normals,
            uvs: piece.uvs,
            emission: piece.emission,
            two_sided: s.two_sided,
            light_offset: None,
            instance,
        });
    }

    /// Validated key times, or None when keys are equally spaced over [0, 1] already.
    pub(super) fn key_times(
        &mut self,
        s: &ShapeDesc,
        n: usize,
    ) -> Result<Option<Vec<f32>>, SceneError> {
        let Some(t) = &s.key_times else {
            return Ok(None);
        };
        let times = t.get_ref();
        if times.len() != n {
            return Err(self.err(
                t.span(),
                format!("{} key times for {n} key shapes", times.len()),
            ));
        }
        if times.windows(2).any(|w| !(w[1] > w[0]))
            || times.iter().any(|x| !(0.0..=1.0).contains(x))
        {
            return Err(self.err(
                t.span(),
                "key times must increase strictly and lie in [0, 1]",
            ));
        }
        let equal = times
            .iter()
            .enumerate()
            .all(|(i, &x)| (x - i as f32 / (n - 1) as f32).abs() < 1e-6);
        if equal {
            return Ok(None);
        }
        let steps = resampled_steps(times, n);
        self.features.insert(format!(
            "unequally spaced key shapes resampled onto {steps} equal time steps"
        ));
        Ok(Some(times.clone()))
    }

    /// A `[start, end]` sub-interval of the normalised time [0, 1] (default: all of it).
    pub(super) fn time_interval(
        &self,
        v: &Option<Spanned<[f32; 2]>>,
        what: &str,
    ) -> Result<(f32, f32), SceneError> {
        let Some(r) = v else { return Ok((0.0, 1.0)) };
        let [a, b] = *r.get_ref();
        if !(0.0..=1.0).contains(&a) || !(0.0..=1.0).contains(&b) || !(a <= b) {
            return Err(self.err(
                r.span(),
                format!("{what}, both in [0, 1] and in order; got [{a}, {b}]"),
            ));
        }
        Ok((a, b))
    }

    pub(super) fn trs(&self, t: &TransformDesc) -> Result<Trs, SceneError> {
        let scale = match &t.scale {
            None => Vec3::ONE,
            Some(desc::ScaleDesc::Uniform(s)) => Vec3::splat(*s),
            Some(desc::ScaleDesc::Axes(a)) => Vec3::from(*a),
        };
        let rotation = match &t.rotate {
            None => Quat::IDENTITY,
            Some(r) => rotation(*r.get_ref()).map_err(|e| self.err(r.span(), e))?,
        };
        check_scale(scale).map_err(|e| SceneError::invalid(self.path, e))?;
        Ok(Trs {
            scale,
            rotation,
            translation: t.translate.map_or(Vec3::ZERO, |v| Vec3::from(v.0)),
        })
    }
}

/// The translations that move a piece's first key shape onto each of its keys, where
/// its keys differ by nothing else (None otherwise, or with one key): every vertex's
/// offset within 16 ulps of the piece's largest coordinate (1.9e-6 of it) of the mean
/// offset, every vertex finite, and every key's normals equal to the first key's. The
/// bound covers the rounding of files that print 7 significant digits: two such roundings
/// and the f32 parse deviate by up to about 9.4 ulps (the killeroo pair's offsets deviate
/// from their mean by up to 4.2).
fn rigid_translation(piece: &Part) -> Option<Vec<Trs>> {
    let (first, rest) = piece.keys.split_first()?;
    if rest.is_empty() || first.is_empty() || !piece.keys.iter().flatten().all(|p| p.is_finite()) {
        return None;
    }
    if let Some(normals) = &piece.normals {
        if normals.iter().any(|n| n != &normals[0]) {
            return None;
        }
    }
    let largest = piece
        .keys
        .iter()
        .flatten()
        .fold(0.0f32, |m, p| m.max(p.abs().max_element()));
    let tolerance = Vec3::splat(16.0 * f32::EPSILON * largest);
    let mut keys = vec![Trs::IDENTITY];
    for key in rest {
        let sum = first.iter().zip(key).fold(glam::DVec3::ZERO, |s, (a, b)| {
            s + (b.as_dvec3() - a.as_dvec3())
        });
        let offset = (sum / first.len() as f64).as_vec3();
        let rigid = first
            .iter()
            .zip(key)
            .all(|(a, b)| ((*b - *a) - offset).abs().cmple(tolerance).all());
        if !rigid {
            return None;
        }
        keys.push(Trs {
            translation: offset,
            ..Trs::IDENTITY
        });
    }
    Some(keys)
}

/// The rotation `[axis_x, axis_y, axis_z, degrees]` (the `rotate` of a transform).
pub(super) fn rotation([x, y, z, deg]: [f32; 4]) -> Result<Quat, &'static str> {
    let axis = Vec3::new(x, y, z);
    if !(axis.length_squared() > 0.0) || !deg.is_finite() || !axis.is_finite() {
        return Err("rotate is [axis_x, axis_y, axis_z, degrees] with a non-zero axis");
    }
    Ok(Quat::from_axis_angle(axis.normalize(), deg.to_radians()))
}

/// Checks the `scale` of a transform.
pub(super) fn check_scale(scale: Vec3) -> Result<(), &'static str> {
    if !scale.is_finite() || scale.cmpeq(Vec3::ZERO).any() {
        return Err("scale must be finite and non-zero");
    }
    Ok(())
}

/// How many equally spaced steps key shapes at `times` (`n` of them) are resampled onto:
/// enough that the closest two keys are a step apart.
fn resampled_steps(times: &[f32], n: usize) -> usize {
    let min_gap = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f32::INFINITY, f32::min);
    ((1.0 / min_gap).ceil() as usize + 1).clamp(n, MAX_TIME_STEPS)
}

/// Resamples key arrays given at increasing `times` onto equally spaced steps over [0, 1]
/// (holding the first and last key outside their range).
pub(super) fn resample(keys: &[Vec<Vec3>], times: &[f32]) -> Vec<Vec<Vec3>> {
    let steps = resampled_steps(times, keys.len());
    (0..steps)
        .map(|j| {
            let t = j as f32 / (steps - 1) as f32;
            let k = times.partition_point(|&x| x <= t).clamp(1, times.len() - 1) - 1;
            let w = ((t - times[k]) / (times[k + 1] - times[k])).clamp(0.0, 1.0);
            keys[k]
                .iter()
                .zip(&keys[k + 1])
                .map(|(a, b)| a.lerp(*b, w))
                .collect()
        })
        .collect()
}
