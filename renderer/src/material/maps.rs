//! Surface maps: what a material changes about the surface itself rather than its
//! scattering, for every material kind alike: an alpha cut-out (traced by the
//! accelerators, see [`crate::alpha`]) and a normal or bump map (the shading normal).
//!
//! Shading normals from maps follow the rule of interpolated normals: a map's normal is
//! used only when it is finite and on the front side of the geometric normal; otherwise
//! the interpolated normal stays. The integrator then keeps every direction on the
//! geometric side its lobe says ([`crate::integrator::Vertex::valid`]), so no map can leak
//! light through a surface.

use crate::texture::{Param, TextureParam};
use glam::{Vec2, Vec3};

/// Which way a tangent-space normal map's green channel points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TangentConvention {
    /// Green towards +v, up the image (OpenGL's; Blender, glTF, Mitsuba, pbrt).
    #[default]
    OpenGl,
    /// Green towards −v, down the image (DirectX's; 3ds Max, CryEngine, Unreal; Crytek
    /// Sponza's `_ddn` maps).
    DirectX,
}

crate::names::named_enum!(TangentConvention, "normal-map convention", {
    OpenGl => "opengl",
    DirectX => "directx",
});

/// A map that replaces the shading normal.
#[derive(Clone, Debug)]
pub enum NormalMap {
    /// A tangent-space normal map: rgb in [0, 1] is the normal `2·rgb − 1` in the frame
    /// (tangent along ∂p/∂u, bitangent towards ∂p/∂v, the interpolated normal), with green
    /// towards +v ([`TangentConvention::OpenGl`]) or −v (`DirectX`). Read as linear data.
    Tangent(TextureParam, TangentConvention),
    /// A height map: the texture's channel times its scale is a displacement along the
    /// normal, in scene units (pbrt's bump mapping, without the normal's own variation).
    Bump(TextureParam),
}

/// The maps of one material (none: an opaque surface shaded with its interpolated
/// normals, which costs nothing).
#[derive(Clone, Debug, Default)]
pub struct SurfaceMaps {
    /// Coverage in [0, 1]: 0 is a hole, 1 solid (from `alpha` or MTL `map_d`).
    pub alpha: Option<Param<f32>>,
    /// A normal or bump map.
    pub normal: Option<NormalMap>,
}

impl NormalMap {
    /// The shading normal at texture coordinates `uv`, from the interpolated normal `ns`
    /// (unit, on the side of the unit geometric normal `ng`) and the surface derivatives;
    /// `ns` itself where the map cannot be applied (no usable ∂p/∂u, or a normal not in
    /// front of `ng`).
    pub fn shading_normal(&self, ns: Vec3, ng: Vec3, uv: Vec2, dpdu: Vec3, dpdv: Vec3) -> Vec3 {
        let n = match self {
            NormalMap::Tangent(t, convention) => {
                let mut c = t.texture.lookup(uv, t.wrap, false).truncate() * 2.0 - Vec3::ONE;
                if *convention == TangentConvention::DirectX {
                    c.y = -c.y;
                }
                let tangent = (dpdu - ns * ns.dot(dpdu)).normalize_or_zero();
                if tangent == Vec3::ZERO {
                    return ns;
                }
                let mut bitangent = ns.cross(tangent);
                if bitangent.dot(dpdv) < 0.0 {
                    bitangent = -bitangent;
                }
                (tangent * c.x + bitangent * c.y + ns * c.z).normalize_or_zero()
            }
            NormalMap::Bump(t) => {
                let (_, grad) = t.texture.gradient(uv, t.wrap, t.channel as usize);
                let grad = grad * t.scale;
                let du = dpdu + ns * grad.x;
                let dv = dpdv + ns * grad.y;
                let n = du.cross(dv).normalize_or_zero();
                if n.dot(ns) < 0.0 {
                    -n
                } else {
                    n
                }
            }
        };
        if n.is_finite() && n.dot(ng) > 0.0 {
            n
        } else {
            ns
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::texture::{Channel, Texture, Wrap};
    use std::sync::Arc;

    fn param(t: Texture, scale: f32) -> TextureParam {
        TextureParam {
            texture: Arc::new(t),
            channel: Channel::R,
            scale,
            wrap: Wrap::Repeat,
            srgb: false,
            max: f32::INFINITY,
        }
    }

    #[test]
    fn a_flat_normal_map_keeps_the_normal_and_a_tilted_one_tilts_towards_u() {
        let (ns, dpdu, dpdv) = (Vec3::Z, Vec3::X, Vec3::Y);
        let flat = NormalMap::Tangent(
            param(Texture::from_f32(1, 1, 3, vec![0.5, 0.5, 1.0], true), 1.0),
            TangentConvention::OpenGl,
        );
        let n = flat.shading_normal(ns, ns, Vec2::ZERO, dpdu, dpdv);
        assert!((n - ns).length() < 1e-6);
        let tilted = NormalMap::Tangent(
            param(Texture::from_f32(1, 1, 3, vec![1.0, 0.5, 1.0], true), 1.0),
            TangentConvention::OpenGl,
        );
        let n = tilted.shading_normal(ns, ns, Vec2::ZERO, dpdu, dpdv);
        assert!((n - Vec3::new(1.0, 0.0, 1.0).normalize()).length() < 1e-6);
        // A map normal behind the geometric normal is refused: the interpolated one stays.
        let behind = NormalMap::Tangent(
            param(Texture::from_f32(1, 1, 3, vec![1.0, 0.5, 0.0], true), 1.0),
            TangentConvention::OpenGl,
        );
        let ng = Vec3::new(-0.6, 0.0, 0.8);
        assert_eq!(behind.shading_normal(ns, ng, Vec2::ZERO, dpdu, dpdv), ns);
        // No derivatives (no texture coordinates): nothing to do.
        assert_eq!(
            tilted.shading_normal(ns, ns, Vec2::ZERO, Vec3::ZERO, Vec3::ZERO),
            ns
        );
    }

    #[test]
    fn green_points_towards_plus_v_in_opengl_and_minus_v_in_directx() {
        // Green 1: the normal tilts along the green axis, +v (OpenGL) or −v (DirectX),
        // whichever way the texture coordinates run over the surface.
        let (ns, dpdu) = (Vec3::Z, Vec3::X);
        let green = Texture::from_f32(1, 1, 3, vec![0.5, 1.0, 1.0], true);
        for dpdv in [Vec3::Y, -Vec3::Y] {
            for (convention, sign) in [
                (TangentConvention::OpenGl, 1.0),
                (TangentConvention::DirectX, -1.0),
            ] {
                let map = NormalMap::Tangent(param(green.clone(), 1.0), convention);
                let n = map.shading_normal(ns, ns, Vec2::ZERO, dpdu, dpdv);
                let want = (sign * dpdv + Vec3::Z).normalize();
                assert!(
                    (n - want).length() < 1e-6,
                    "{convention:?}, dpdv {dpdv}: {n}"
                );
            }
        }
    }

    #[test]
    fn a_bump_ramp_tilts_the_normal_against_its_slope() {
        // Height rising along u by 1 per texture width (4 texels, linear data).
        let ramp = Texture::from_f32(4, 1, 1, vec![0.125, 0.375, 0.625, 0.875], true);
        let bump = NormalMap::Bump(param(ramp, 0.5));
        let n = bump.shading_normal(Vec3::Z, Vec3::Z, Vec2::new(0.5, 0.5), Vec3::X, Vec3::Y);
        // dh/du = 1 · 0.5: the surface (u, v, h) has normal ∝ (−0.5, 0, 1).
        assert!(
            (n - Vec3::new(-0.5, 0.0, 1.0).normalize()).length() < 1e-5,
            "{n}"
        );
    }
}
