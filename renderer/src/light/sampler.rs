//! Choosing which light to sample.

use super::Light;
use crate::math::{remap_into, AliasTable};
use crate::spawn::{gamma, SurfacePoint};
use glam::Vec3;
use std::f32::consts::PI;

/// Picks a light for a receiving point. The receiver is part of the interface so that a
/// spatial (many-light) sampler can implement it; implementations must agree between
/// `sample` and `pmf`.
pub trait LightSampler {
    /// A light index, its probability, and `u` made uniform in [0, 1) again given that
    /// choice (so that it can also sample the point on the light), from one uniform
    /// number `u`.
    fn sample(&self, receiver: &SurfacePoint, u: f32) -> Option<(u32, f32, f32)>;
    /// The probability that [`LightSampler::sample`] picks `light` for `receiver`.
    fn pmf(&self, receiver: &SurfacePoint, light: u32) -> f32;
}

/// Chooses lights in proportion to their emitted power, with an alias table (O(1) per
/// choice), independently of the receiver.
#[derive(Clone, Debug, Default)]
pub struct PowerLightSampler {
    table: AliasTable,
}

impl PowerLightSampler {
    /// The sampler for `lights` in a scene of bounding radius `radius` (which sets the
    /// environment's share: the power it delivers into the scene).
    pub fn new(lights: &[Light], radius: f32) -> PowerLightSampler {
        let weights: Vec<f32> = lights
            .iter()
            .map(|l| match l {
                Light::Triangle(t) => t.power(),
                Light::Environment(e) => e.power(radius),
            })
            .collect();
        PowerLightSampler {
            table: AliasTable::new(&weights),
        }
    }

    /// Whether no light has power.
    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }

    /// The alias table the choice draws from (a copy of it in another layout draws the
    /// same choices through [`crate::math::alias_draw`]).
    pub fn table(&self) -> &AliasTable {
        &self.table
    }
}

impl LightSampler for PowerLightSampler {
    fn sample(&self, _: &SurfacePoint, u: f32) -> Option<(u32, f32, f32)> {
        (!self.table.is_empty()).then(|| self.table.sample_with_pmf(u))
    }

    fn pmf(&self, _: &SurfacePoint, light: u32) -> f32 {
        self.table.pmf(light as usize)
    }
}

/// Power of a uniform emitter of radiance luminance `lum` over `area` (one face):
/// π·A·L.
pub(super) fn area_power(area: f32, lum: f32) -> f32 {
    PI * area * lum
}

/// Power weight of an infinite light of luminance `lum`: π·R²·L, R the scene's bounding
/// radius (pbrt's estimate of the power it delivers into the scene).
pub(super) fn infinite_power(lum: f32, radius: f32) -> f32 {
    PI * radius * radius * lum
}

/// How the light sampled at each vertex is chosen (`[render] light_choice`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LightChoice {
    /// By each light's estimated contribution at the receiver ([`SpatialLightSampler`])
    /// where that can pay; by power where not ([`spatial_refusal`] says why). The
    /// default: on scenes of several area lights it needs fewer samples for the same
    /// error (README, "Choosing the light").
    #[default]
    Spatial,
    /// By power, independently of the receiver ([`PowerLightSampler`]).
    Power,
}

crate::names::named_enum!(LightChoice, "light choice", {
    Spatial => "spatial",
    Power => "power",
});

/// How far behind its plane, as a fraction of its bounding radius, a point may be and
/// still be weighed by a one-sided light: a point that rounding puts just behind the
/// plane may still be lit by the light's samples (not a ray offset).
const BEHIND_MARGIN: f32 = 1.0 / 8192.0;

/// How far off the first triangle's plane (as a fraction of its size) and how far
/// turned (the cosine between normals) an emitter's triangles may be and still count as
/// one planar emitter ([`spatial_refusal`]).
const PLANAR_OFFSET: f32 = 1.0 / 8192.0;
const PLANAR_COS: f32 = 0.9999;

/// The most emissive triangles [`SpatialLightSampler`] chooses among: every choice weighs
/// all of them, in one SIMD loop over this many slots.
pub const SPATIAL_MAX_LIGHTS: usize = 16;

type Slots = [f32; SPATIAL_MAX_LIGHTS];

/// What [`SpatialLightSampler`] knows of its fixed triangle lights, one array per value
/// (slot `i`: light `i`; unused slots have `phi` 0): a bounding sphere about each one's
/// centroid, its plane's normal and how much it emits.
#[derive(Clone, Debug, Default)]
struct LightBounds {
    centre: [Slots; 3],
    /// Squared radius of the sphere about the centre holding the triangle.
    radius2: Slots,
    /// How far behind its plane a point may be and still count as in front
    /// (`f32::INFINITY` where both faces emit), besides the rounding of `p − centre`
    /// (`importance` adds that): rounding never zeroes a point a sample could light.
    margin: Slots,
    /// `|centre|₁`, for the rounding bound of `p − centre`.
    centre_l1: Slots,
    /// Unit normal by winding (the emitting side of a one-sided light).
    n: [Slots; 3],
    /// Luminance of the radiance times the area (0: lights nothing).
    phi: Slots,
}

impl LightBounds {
    /// Puts `shape` (its radiance's luminance `lum`) in slot `i`.
    fn set(&mut self, i: usize, shape: &super::TriangleShape, lum: f32, two_sided: bool) {
        let [p0, p1, p2] = shape.corners;
        let centre = (p0 + p1 + p2) / 3.0;
        let radius2 = [p0, p1, p2]
            .iter()
            .map(|p| p.distance_squared(centre))
            .fold(0.0, f32::max);
        for c in 0..3 {
            self.centre[c][i] = centre[c];
            self.n[c][i] = shape.n[c];
        }
        self.radius2[i] = radius2;
        self.centre_l1[i] = centre.abs().element_sum();
        self.margin[i] = if two_sided {
            f32::INFINITY
        } else {
            BEHIND_MARGIN * radius2.sqrt()
        };
        // A degenerate triangle lights nothing (its samples are refused too).
        self.phi[i] = if radius2 > 0.0 && shape.area > 0.0 {
            lum * shape.area
        } else {
            0.0
        };
    }

    /// Slot `i`'s estimate of its light's contribution at a receiver at `p` with unit
    /// normal `n`. The receiver's normal enters only as |cos|, so the choice at a vertex
    /// and the pmf of a hit from it agree whichever way its normal was turned. Zero only
    /// where the light cannot light `p`: behind a one-sided emitter (beyond `margin`), or
    /// without emission. Otherwise `phi` times bounds of the cosines at the light and at
    /// the receiver over the light's bounding sphere, over the squared distance (`phi /
    /// radius²` inside the sphere): pbrt-v4's light-bounds importance for a single planar
    /// emitter. Plain float arithmetic without branches: LLVM vectorises loops of it
    /// (over slots here, over lanes in the lane kernel) in the kernel's instruction set,
    /// and every loop computes the same bits.
    #[inline(always)]
    fn importance(&self, i: usize, p: Vec3, n: Vec3) -> f32 {
        let to = Vec3::new(
            p.x - self.centre[0][i],
            p.y - self.centre[1][i],
            p.z - self.centre[2][i],
        );
        let nl = Vec3::new(self.n[0][i], self.n[1][i], self.n[2][i]);
        let (r2, phi) = (self.radius2[i], self.phi[i]);
        let d2 = to.length_squared();
        let front = nl.dot(to);
        let inv_d = 1.0 / d2.sqrt();
        let sin_a2 = (r2 / d2).min(1.0);
        let (sin_a, cos_a) = (sin_a2.sqrt(), (1.0 - sin_a2).sqrt());
        // cos(max(0, θ − α)) from cos θ: the largest cosine over the sphere's cone.
        let bound = |cos_t: f32| {
            let cos_t = cos_t.min(1.0);
            let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
            if cos_t >= cos_a {
                1.0
            } else {
                cos_t * cos_a + sin_t * sin_a
            }
        };
        let cos_l = front.abs() * inv_d;
        let cos_r = n.dot(to).abs() * inv_d;
        let outside = phi * bound(cos_l) * bound(cos_r) / d2;
        let v = if d2 <= r2 { phi / r2 } else { outside };
        // The plane test's rounding: `to` and `front` err by a few ulps of the
        // coordinates' magnitudes (a small light far from the origin has a margin far
        // below them).
        let rounding = gamma(5) * (self.centre_l1[i] + p.abs().element_sum());
        let lit = (front >= -(self.margin[i] + rounding)) & (phi > 0.0);
        if lit {
            v
        } else {
            0.0
        }
    }

    /// Every slot's [`LightBounds::importance`] at (`p`, `n`), in one loop over the slots.
    #[inline(always)]
    fn weigh(&self, p: Vec3, n: Vec3) -> Slots {
        let mut w = [0.0; SPATIAL_MAX_LIGHTS];
        for (i, w) in w.iter_mut().enumerate() {
            *w = self.importance(i, p, n);
        }
        w
    }
}

/// Chooses among up to [`SPATIAL_MAX_LIGHTS`] fixed triangle lights in proportion to
/// their estimated contributions at the receiver (`LightBounds::weigh`), and the
/// environment (if any) with its power share, or always where no triangle can light the
/// receiver.
#[derive(Clone, Debug)]
pub struct SpatialLightSampler {
    /// Lights `0..count`, the triangles.
    bounds: LightBounds,
    count: usize,
    /// The environment's light index and its probability where a triangle can light the
    /// receiver.
    environment: Option<(u32, f32)>,
}

impl SpatialLightSampler {
    /// The sampler for `lights` (triangles first, then at most one environment), with the
    /// environment's probability taken from `power`; where it would not serve them, why
    /// ([`spatial_refusal`]).
    pub fn new(
        lights: &[Light],
        power: &PowerLightSampler,
    ) -> Result<SpatialLightSampler, &'static str> {
        if let Some(why) = spatial_refusal(lights) {
            return Err(why);
        }
        let mut bounds = LightBounds::default();
        let mut count = 0;
        let mut environment = None;
        for (i, l) in lights.iter().enumerate() {
            match l {
                // Every triangle is fixed, and there are at most `SPATIAL_MAX_LIGHTS`
                // (`spatial_refusal`).
                Light::Triangle(t) => {
                    if let Some(shape) = &t.fixed {
                        let lum = crate::math::luminance(t.radiance);
                        bounds.set(count, shape, lum, t.two_sided);
                        count += 1;
                    }
                }
                Light::Environment(_) => environment = Some((i as u32, power.table.pmf(i))),
            }
        }
        Ok(SpatialLightSampler {
            bounds,
            count,
            environment,
        })
    }

    /// Emissive triangles chosen among: lights `0..count`.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Light `i`'s weight at `receiver` (`i < count`; its normal unsigned): the lane
    /// kernel weighs the lights across its lanes with this, the same bits as
    /// [`LightSampler::sample`] here.
    #[inline(always)]
    pub fn weight(&self, i: usize, receiver: &SurfacePoint) -> f32 {
        self.bounds.importance(i, receiver.p, receiver.n)
    }

    /// The sum of `weights` (light `i`'s at `weights[i]`, `i < count`), in light order.
    #[inline(always)]
    pub fn total(&self, weights: impl Fn(usize) -> f32) -> f32 {
        // A chain of `count` additions (not the 16 slots').
        (0..self.count).map(weights).sum()
    }

    /// The triangles' probability together and the environment's, given the weights'
    /// sum.
    #[inline(always)]
    fn shares(&self, total: f32) -> (f32, f32) {
        let p_env = self.environment.map_or(0.0, |(_, p)| p);
        // (An infinite total, from an emitter whose power overflows, would make every
        // share NaN: such a receiver is left to the environment, as an unlit one.)
        if total > 0.0 && total.is_finite() {
            (1.0 - p_env, p_env)
        } else {
            (0.0, if self.environment.is_some() { 1.0 } else { 0.0 })
        }
    }

    /// [`LightSampler::sample`] given the receiver's weights (`weights(i)` for light `i`)
    /// and their sum ([`SpatialLightSampler::total`]).
    #[inline(always)]
    pub fn pick(
        &self,
        weights: impl Fn(usize) -> f32,
        total: f32,
        u: f32,
    ) -> Option<(u32, f32, f32)> {
        let (p_tri, p_env) = self.shares(total);
        // The environment's interval first: the triangles' float remainder falls to the
        // last triangle with a share.
        if let Some((env, _)) = self.environment {
            if u < p_env {
                return Some((env, p_env, remap_into(u, 0.0, p_env)));
            }
        }
        if !(p_tri > 0.0) {
            return None;
        }
        let mut lo = p_env;
        let mut last = None;
        for i in 0..self.count {
            let p = p_tri * (weights(i) / total);
            if p > 0.0 {
                if u < lo + p {
                    return Some((i as u32, p, remap_into(u, lo, p)));
                }
                last = Some((i as u32, p, lo));
            }
            lo += p;
        }
        last.map(|(i, p, lo)| (i, p, remap_into(u, lo, p)))
    }
}

impl LightSampler for SpatialLightSampler {
    #[inline(always)]
    fn sample(&self, receiver: &SurfacePoint, u: f32) -> Option<(u32, f32, f32)> {
        let w = self.bounds.weigh(receiver.p, receiver.n);
        self.pick(|i| w[i], self.total(|i| w[i]), u)
    }

    #[inline(always)]
    fn pmf(&self, receiver: &SurfacePoint, light: u32) -> f32 {
        let w = self.bounds.weigh(receiver.p, receiver.n);
        let total = self.total(|i| w[i]);
        let (p_tri, p_env) = self.shares(total);
        let l = light as usize;
        if l < self.count {
            if p_tri > 0.0 {
                p_tri * (w[l] / total)
            } else {
                0.0
            }
        } else if self.environment.is_some_and(|(env, _)| env == light) {
            p_env
        } else {
            0.0
        }
    }
}

/// Why a spatial choice would not serve `lights` (None: it would): no emissive triangle,
/// a moving emitter (its weight would need bounds over the shutter), more than
/// [`SPATIAL_MAX_LIGHTS`] triangles, or one planar emitter alone, which is weighed nearly
/// as its power from everywhere (the Cornell box's quad: two triangles side by side,
/// facing the same way), so that the spatial choice would cost time for nothing (README,
/// "Choosing the light"). An environment beside triangles, two emitters or a non-planar
/// one can be weighed differently.
pub fn spatial_refusal(lights: &[Light]) -> Option<&'static str> {
    let triangles: Vec<&super::TriangleLight> = lights
        .iter()
        .filter_map(|l| match l {
            Light::Triangle(t) => Some(t),
            Light::Environment(_) => None,
        })
        .collect();
    let Some(first) = triangles.first() else {
        return Some("no emissive triangles");
    };
    let fixed: Option<Vec<super::TriangleShape>> = triangles.iter().map(|t| t.fixed).collect();
    let Some(shapes) = fixed else {
        return Some("an emitter moves");
    };
    if triangles.len() > SPATIAL_MAX_LIGHTS {
        return Some("more emissive triangles than it weighs");
    }
    if triangles.len() < lights.len() {
        return None;
    }
    let (plane, p0) = (shapes[0].n, shapes[0].corners[0]);
    let scale = (shapes[0].corners[1] - p0)
        .length()
        .max((shapes[0].corners[2] - p0).length());
    let off_plane = |shape: &super::TriangleShape| {
        shape.n.dot(plane) < PLANAR_COS
            || shape
                .corners
                .iter()
                .any(|c| plane.dot(*c - p0).abs() > PLANAR_OFFSET * scale)
    };
    let one_planar_emitter = triangles
        .iter()
        .zip(&shapes)
        .all(|(t, s)| t.mesh == first.mesh && !off_plane(s));
    one_planar_emitter.then_some("one planar emitter, weighed alike from everywhere")
}

/// The light sampler a scene uses: a closed set, matched at every choice.
#[derive(Clone, Debug)]
pub enum ChoiceSampler {
    /// [`PowerLightSampler`].
    Power(PowerLightSampler),
    /// [`SpatialLightSampler`] (boxed: its 16 light slots take about 600 bytes).
    Spatial(Box<SpatialLightSampler>),
}

impl Default for ChoiceSampler {
    fn default() -> Self {
        ChoiceSampler::Power(PowerLightSampler::default())
    }
}

impl ChoiceSampler {
    /// The sampler `choice` asks for over `lights` (`power`: their power sampler), as
    /// [`LightChoice`] resolves it for them.
    pub fn new(lights: &[Light], power: PowerLightSampler, choice: LightChoice) -> ChoiceSampler {
        let spatial = match choice {
            LightChoice::Spatial => SpatialLightSampler::new(lights, &power).ok(),
            LightChoice::Power => None,
        };
        match spatial {
            Some(s) => ChoiceSampler::Spatial(Box::new(s)),
            None => ChoiceSampler::Power(power),
        }
    }

    /// The choice as resolved for the scene's lights (a spatial one asked for may be by
    /// power: [`spatial_refusal`]).
    pub fn choice(&self) -> LightChoice {
        match self {
            ChoiceSampler::Power(_) => LightChoice::Power,
            ChoiceSampler::Spatial(_) => LightChoice::Spatial,
        }
    }

    /// Whether the choice depends on the receiver.
    pub fn is_spatial(&self) -> bool {
        self.choice() == LightChoice::Spatial
    }
}

impl LightSampler for ChoiceSampler {
    #[inline(always)]
    fn sample(&self, receiver: &SurfacePoint, u: f32) -> Option<(u32, f32, f32)> {
        match self {
            ChoiceSampler::Power(s) => s.sample(receiver, u),
            ChoiceSampler::Spatial(s) => s.sample(receiver, u),
        }
    }

    #[inline(always)]
    fn pmf(&self, receiver: &SurfacePoint, light: u32) -> f32 {
        match self {
            ChoiceSampler::Power(s) => s.pmf(receiver, light),
            ChoiceSampler::Spatial(s) => s.pmf(receiver, light),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::light::{Emitter, Lights};
    use crate::scene::load_scene_str;
    use crate::testing::chi2::chi2_test_counts;
    use std::path::Path;

    /// A constant sky and a one-sided quad facing down at y = 2 (its triangles: lights 0
    /// and 1).
    const SKY_AND_QUAD: &str = r#"
            version = 1
            [camera]
            look_from = [0, 0, 5]
            look_at = [0, 0, 0]
            [environment]
            radiance = [0.2, 0.2, 0.3]
            [[shapes]]
            type = "quad"
            corners = [[-1, 2, -1], [1, 2, -1], [1, 2, 1], [-1, 2, 1]]
            emission = [5, 5, 5]
            "#;

    /// [`SKY_AND_QUAD`] with a quad facing +x at x = −3 (lights 2 and 3) and a two-sided
    /// one (4 and 5): three emitters and the sky, so the choice is spatial.
    fn lights() -> Lights {
        let more = r#"
            [[shapes]]
            type = "quad"
            corners = [[-3, 0, 0.5], [-3, 0, -0.5], [-3, 1, -0.5], [-3, 1, 0.5]]
            emission = [1, 2, 1]
            [[shapes]]
            type = "quad"
            corners = [[2, -1, 2], [3, -1, 2], [3, 0, 3], [2, 0, 3]]
            emission = [3, 1, 1]
            two_sided = true
            "#;
        let scene = load_scene_str(
            &format!("{SKY_AND_QUAD}{more}"),
            Path::new("spatial-test.toml"),
        )
        .unwrap();
        scene.lights
    }

    fn spatial(lights: &Lights) -> &SpatialLightSampler {
        match lights.sampler() {
            ChoiceSampler::Spatial(s) => s,
            ChoiceSampler::Power(_) => panic!("the choice is by power"),
        }
    }

    /// Random receivers (points in a box around the lights, unit normals).
    fn receivers(n: usize) -> Vec<SurfacePoint> {
        let mut u = crate::testing::Uniform(0x5eed);
        (0..n)
            .map(|_| SurfacePoint {
                p: Vec3::new(
                    6.0 * u.next() - 3.5,
                    4.0 * u.next() - 1.5,
                    6.0 * u.next() - 3.0,
                ),
                p_error: Vec3::ZERO,
                n: crate::math::sample_uniform_sphere(glam::Vec2::new(u.next(), u.next())),
            })
            .collect()
    }

    /// At every receiver: the probabilities sum to one, the one `sample` reports is
    /// `pmf`'s, the chosen lights follow `pmf` and the remapped number is uniform given
    /// the choice (chi-square tests), and `pick` with the lane kernel's weights chooses
    /// the same, bit for bit.
    #[test]
    fn chi2_spatial_choice_follows_its_pmf() {
        const BINS: usize = 8;
        let lights = lights();
        let s = spatial(&lights);
        let sampler = lights.sampler();
        let n_lights = s.count() + 1;
        let receivers = receivers(12);
        let tests = receivers.len() * 2;
        let mut random = crate::testing::Uniform(0x2545_f491_4f6c_dd1d);
        for r in &receivers {
            let pmf: Vec<f32> = (0..n_lights as u32).map(|l| sampler.pmf(r, l)).collect();
            let sum: f32 = pmf.iter().sum();
            assert!((sum - 1.0).abs() < 1e-5, "pmfs {pmf:?} sum to {sum}");
            let mut counts = vec![0u64; n_lights];
            let mut remapped = vec![[0u64; BINS]; n_lights];
            let draws = 40_000;
            let weights: Vec<f32> = (0..s.count()).map(|l| s.weight(l, r)).collect();
            let total = s.total(|l| weights[l]);
            for _ in 0..draws {
                let u = random.next();
                let (i, p, ux) = sampler
                    .sample(r, u)
                    .expect("a light can light every receiver");
                assert_eq!(p, pmf[i as usize], "light {i} at {:?}", r.p);
                assert!((0.0..1.0).contains(&ux));
                assert_eq!(s.pick(|l| weights[l], total, u), Some((i, p, ux)));
                counts[i as usize] += 1;
                remapped[i as usize][(ux * BINS as f32) as usize] += 1;
            }
            let expected: Vec<f64> = pmf.iter().map(|&p| p as f64 * draws as f64).collect();
            let (p, passed) = chi2_test_counts(&expected, &counts, 0.01, tests);
            assert!(passed, "choices {counts:?} against {expected:?}: p = {p}");
            let chosen: Vec<_> = remapped
                .iter()
                .filter(|c| c.iter().sum::<u64>() > 50)
                .collect();
            for c in chosen {
                let n = c.iter().sum::<u64>() as f64;
                let (p, passed) = chi2_test_counts(&[n / BINS as f64; BINS], c, 0.01, tests * 4);
                assert!(passed, "remapped numbers not uniform: p = {p}, {c:?}");
            }
        }
    }

    /// A one-sided light weighs nothing behind its plane and something everywhere in
    /// front of it, however close to the plane; the receiver's normal counts unsigned.
    #[test]
    fn a_weight_is_zero_only_where_the_light_cannot_light() {
        let lights = lights();
        let s = spatial(&lights);
        // Light 0 is the downward quad's first triangle, in the plane y = 2.
        let at_x = |x: f32, y: f32, n: Vec3| {
            s.weight(
                0,
                &SurfacePoint {
                    p: Vec3::new(x, y, 0.2),
                    p_error: Vec3::ZERO,
                    n,
                },
            )
        };
        let at = |y: f32, n: Vec3| at_x(0.3, y, n);
        assert_eq!(at(2.5, Vec3::Y), 0.0, "behind the emitting side");
        // Beside the light, outside its bounding sphere (radius² 20/9 about x = 1/3):
        // just in front of its plane, and behind it by less than the margin (by more,
        // nothing).
        assert!(at_x(5.0, 2.0 - 1e-6, Vec3::Y) > 0.0, "just in front");
        // (The margin is the radius / 8192, 1.8e-4; the rounding bound about 3e-6.)
        assert!(at_x(5.0, 2.0 + 1e-4, Vec3::Y) > 0.0, "within the margin");
        assert_eq!(
            at_x(5.0, 2.0 + 1e-2, Vec3::Y),
            0.0,
            "behind, past the margin"
        );
        assert!(at(-40.0, Vec3::X) > 0.0, "far away, the normal across");
        let tilted = Vec3::new(0.3, 0.9, -0.2).normalize();
        for y in [0.0, -3.0] {
            assert_eq!(at(y, tilted), at(y, -tilted), "unsigned normal at y = {y}");
        }
        // (Outside the light's bounding sphere: inside it, every point weighs alike.)
        assert_eq!(at(1.9, Vec3::Y), at(1.5, Vec3::Y));
        for y in [0.0, -3.0] {
            assert!(at(y, Vec3::Y) > at(y - 1.0, Vec3::Y), "nearer weighs more");
        }
        // The two-sided light (lights 4 and 5) weighs the same from both sides: points
        // mirrored through triangle 4's plane at its centroid.
        let normal = Vec3::new(0.0, -1.0, 1.0).normalize();
        let pair = |p: Vec3| {
            let r = SurfacePoint {
                p,
                p_error: Vec3::ZERO,
                n: normal,
            };
            s.weight(4, &r)
        };
        let c = Vec3::new(8.0, -2.0, 7.0) / 3.0;
        // (At distance 2, outside the bounding sphere of radius 1.)
        let (front, back) = (pair(c + 2.0 * normal), pair(c - 2.0 * normal));
        assert!(
            front > 0.0 && (front - back).abs() <= 1e-6 * front,
            "{front} vs {back}"
        );
    }

    /// Where no triangle can light the receiver, the environment is chosen always; without
    /// one, nothing is.
    #[test]
    fn behind_every_triangle_the_environment_takes_every_choice() {
        let geometry_scene = load_scene_str(SKY_AND_QUAD, Path::new("behind.toml")).unwrap();
        let lights = &geometry_scene.lights;
        let s = spatial(lights);
        let above = SurfacePoint {
            p: Vec3::new(0.0, 3.0, 0.0),
            p_error: Vec3::ZERO,
            n: Vec3::Y,
        };
        let env = s.count() as u32;
        assert_eq!(lights.sampler().pmf(&above, env), 1.0);
        assert_eq!(lights.sampler().pmf(&above, 0), 0.0);
        for u in [0.0, 0.3, 0.99] {
            assert_eq!(lights.sampler().sample(&above, u).map(|c| c.0), Some(env));
        }
        // The same quad alone: one planar emitter, chosen by power.
        let emitter = Emitter {
            mesh: 0,
            instance: None,
            radiance: crate::math::Rgb::ONE,
            two_sided: false,
        };
        let (alone, _) = Lights::build(
            &geometry_scene.geometry,
            &[emitter],
            None,
            LightChoice::Spatial,
        );
        assert!(!alone.sampler().is_spatial());
        assert_eq!(
            alone.spatial_refusal(),
            Some("one planar emitter, weighed alike from everywhere")
        );
    }
}
