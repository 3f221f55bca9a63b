//! The lane kernel: the shading of one wavefront step, [`LANES`] paths at a time in SIMD
//! lanes, for the hits it covers ([`LaneScene`]: meshes, still or deforming over the
//! shutter, with or without shading normals, placed directly or through an instance, fixed
//! or moving rigidly; every material kind (Lambertian, glossy (Lambert + GGX), rough
//! conductor, mirror and smooth dielectric), constant or textured, with or without a
//! normal or bump map; area lights and any environment): every hit of the step.
//!
//! A step's covered hits are shaded in chunks of [`LANES`]. Each chunk is gathered into
//! structure-of-arrays form (one array per coordinate: the hit triangles' corners, the
//! rays, the throughputs, the samplers' seeds), its vertex numbers are drawn across its
//! lanes (where the kernel draws numbers across paths at all: `draw_across`), and it is
//! shaded by loops over lanes whose bodies are the scalar estimator's own functions (hit
//! reconstruction, the light's point sampling, the BSDF lobes' eval, pdf and sampling, the
//! ray offsets, MIS, roulette), and scattered back into the paths. Those bodies are plain
//! float arithmetic without calls or data-dependent loads, so LLVM vectorises the loops in
//! whichever instruction set the wavefront kernel was compiled for (16 lanes: one AVX-512
//! register, two AVX2 ones), and every lane computes the bits the per-path code computes:
//! the image is the path engine's. Branches become masks. Every value a loop body reads is
//! loaded unconditionally: flags combine with `&` and `|` (not `&&`, `||`), kinds are
//! selected from values every lane computed, and the light's point sampling and the
//! Lambertian lobe test their cases once after computing every value. A short-circuit puts
//! a load behind a branch; AVX-512 loads such a value with a masked load, but AVX2 has none
//! for bytes (`bool`), and LLVM's cost model then keeps the whole AVX2 loop scalar (README,
//! "The lane kernel"). Hits are grouped by material kind into three kinds of chunk: the
//! Lambertian ones are shaded with the diffuse lobe alone, the glossy and conductor ones
//! with every reflective lobe in every lane and a select, and the mirror and dielectric
//! ones with their delta lobes and no light sampling; BSDF samples pass as (sample,
//! valid) pairs, not `Option`s (see `bsdf_sample`). Only the loads that depend on a lane's
//! data (the triangle, the chosen light, texture lookups: a textured material's
//! parameters and a normal map's normal, an instance's placement at the lane's time) are
//! gathered in scalar loops; where the lights
//! are a few fixed triangles, the chosen light is blended in across lanes
//! ([`FixedLights`]).
//!
//! Conventions are the estimator's ([`super`]) and the BSDFs' ([`crate::bsdf`]):
//! world-space directions, `_local` in the shading frame, solid-angle pdfs; reflective
//! BSDFs are two-sided by mirroring both directions when `wo` is below the shading
//! surface (`_up`: in that mirrored frame), while a dielectric is shaded from the side
//! its normals face.

use super::wavefront::{Lane, LivePaths, ShadowQueue};
use super::{PathFault, RouletteRule, ShadowQuery};
use crate::bsdf::{mirror_sample, Bsdf, BsdfSample, Diffuse, RoughConductor, SmoothDielectric};
use crate::geometry::{vertex_at, Hit, Ray, TriangleMesh};
use crate::interaction::{
    hit_point, interpolated_normal, oriented_normals, surface_uv, winding_normal,
};
use crate::light::{solid_angle_pdf, ChoiceSampler, Light, TriangleShape, SPATIAL_MAX_LIGHTS};
use crate::material::{Material, MaterialModel, NormalMap, TextureLookup};
use crate::math::{alias_draw, power_heuristic, Frame, Rgb};
use crate::motion::{Placement, Trs};
use crate::multijitter::Pattern;
use crate::sampler::{
    independent_vertex, multijitter_vertex, multijitter_vertex_walking, sobol_vertex, SamplerKind,
};
use crate::scene::{IntegratorKind, RenderSettings, Scene};
use crate::spawn::SurfacePoint;
use crate::texture::footprint;
use glam::{Vec2, Vec3};

/// Paths shaded together: one AVX-512 register of `f32` (two AVX2 ones, four SSE ones).
pub const LANES: usize = 16;

type Lanes<T> = [T; LANES];

/// A 3-vector per lane, one array per coordinate.
#[derive(Clone, Copy)]
struct V3s {
    x: Lanes<f32>,
    y: Lanes<f32>,
    z: Lanes<f32>,
}

impl Default for V3s {
    fn default() -> Self {
        V3s {
            x: [0.0; LANES],
            y: [0.0; LANES],
            z: [0.0; LANES],
        }
    }
}

impl V3s {
    #[inline(always)]
    fn get(&self, k: usize) -> Vec3 {
        Vec3::new(self.x[k], self.y[k], self.z[k])
    }

    #[inline(always)]
    fn set(&mut self, k: usize, v: Vec3) {
        self.x[k] = v.x;
        self.y[k] = v.y;
        self.z[k] = v.z;
    }

    /// Sets lane `k` to `v` where `here`, as a select (no branch: a blend across lanes).
    #[inline(always)]
    fn set_where(&mut self, k: usize, here: bool, v: Vec3) {
        self.x[k] = if here { v.x } else { self.x[k] };
        self.y[k] = if here { v.y } else { self.y[k] };
        self.z[k] = if here { v.z } else { self.z[k] };
    }
}

/// A [`Placement`] per lane, in parts.
#[derive(Clone, Copy, Default)]
struct Placements {
    m: [V3s; 3],
    translation: V3s,
    normal: [V3s; 3],
}

impl Placements {
    #[inline(always)]
    fn get(&self, k: usize) -> Placement {
        Placement {
            m: [self.m[0].get(k), self.m[1].get(k), self.m[2].get(k)],
            translation: self.translation.get(k),
            normal: [
                self.normal[0].get(k),
                self.normal[1].get(k),
                self.normal[2].get(k),
            ],
        }
    }

    #[inline(always)]
    fn set(&mut self, k: usize, p: &Placement) {
        for (soa, v) in self.m.iter_mut().zip(p.m) {
            soa.set(k, v);
        }
        self.translation.set(k, p.translation);
        for (soa, v) in self.normal.iter_mut().zip(p.normal) {
            soa.set(k, v);
        }
    }
}

/// A ray per lane, in parts.
#[derive(Clone, Copy, Default)]
struct Rays {
    o: V3s,
    d: V3s,
    time: Lanes<f32>,
}

impl Rays {
    #[inline(always)]
    fn get(&self, k: usize) -> Ray {
        Ray {
            o: self.o.get(k),
            d: self.d.get(k),
            time: self.time[k],
        }
    }

    #[inline(always)]
    fn set(&mut self, k: usize, r: &Ray) {
        self.o.set(k, r.o);
        self.d.set(k, r.d);
        self.time[k] = r.time;
    }
}

/// The BSDF kinds the lane kernel models.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum LaneBsdfKind {
    Diffuse,
    Glossy,
    Conductor,
    Mirror,
    Dielectric,
}

// The chunk kinds hits are grouped by, a const parameter of the chunk kernels: each
// computes only the lobes of its kinds.
/// Lambertian hits: the diffuse lobe alone.
const LAMBERTIAN: u8 = 0;
/// Glossy and rough-conductor hits (and the mirror points a conductor's roughness
/// texture makes): every reflective lobe in every lane, the lane's own selected.
const REFLECTIVE: u8 = 1;
/// Mirror and dielectric hits: delta lobes only, so no light sampling.
const SPECULAR: u8 = 2;
/// Chunk kinds.
const CHUNK_KINDS: usize = 3;

impl LaneBsdfKind {
    /// The kind of the BSDFs `material` makes (a conductor's are mirrors where its
    /// roughness is below the GGX floor; the conductor's chunk shades both).
    fn of_material(material: &Material) -> LaneBsdfKind {
        match material {
            Material::Diffuse(_) => LaneBsdfKind::Diffuse,
            Material::Glossy(_) => LaneBsdfKind::Glossy,
            Material::Conductor(_) => LaneBsdfKind::Conductor,
            Material::Mirror(_) => LaneBsdfKind::Mirror,
            Material::Dielectric(_) => LaneBsdfKind::Dielectric,
        }
    }

    /// The chunk kind that shades this material kind's hits.
    fn chunk(self) -> u8 {
        match self {
            LaneBsdfKind::Diffuse => LAMBERTIAN,
            LaneBsdfKind::Glossy | LaneBsdfKind::Conductor => REFLECTIVE,
            LaneBsdfKind::Mirror | LaneBsdfKind::Dielectric => SPECULAR,
        }
    }
}

/// A constant BSDF as the lane kernel reads it: the [`Bsdf`] variant's parameters.
#[derive(Clone, Copy, Debug)]
struct LaneBsdf {
    kind: LaneBsdfKind,
    /// The Lambertian albedo (diffuse, and glossy's base) or the mirror's reflectance.
    reflectance: Rgb,
    /// The GGX lobe's (glossy, conductor).
    f0: Rgb,
    alpha: f32,
    /// Glossy's probability of sampling its GGX lobe.
    p_specular: f32,
    /// The dielectric's relative index of refraction.
    eta: f32,
}

impl LaneBsdf {
    /// A BSDF of kind `kind` whose parameters are yet to be set.
    fn of_kind(kind: LaneBsdfKind) -> LaneBsdf {
        LaneBsdf {
            kind,
            reflectance: Rgb::ZERO,
            f0: Rgb::ZERO,
            alpha: 1.0,
            p_specular: 0.0,
            eta: 1.0,
        }
    }

    /// The lane kernel's form of `bsdf`.
    fn of(bsdf: &Bsdf) -> LaneBsdf {
        let mut b = LaneBsdf::of_kind(LaneBsdfKind::Diffuse);
        match bsdf {
            Bsdf::Diffuse(d) => b.reflectance = d.reflectance,
            Bsdf::Glossy(g) => {
                b.kind = LaneBsdfKind::Glossy;
                b.reflectance = g.diffuse.reflectance;
                b.f0 = g.specular.f0;
                b.alpha = g.specular.alpha;
                b.p_specular = g.p_specular();
            }
            Bsdf::Conductor(c) => {
                b.kind = LaneBsdfKind::Conductor;
                b.f0 = c.f0;
                b.alpha = c.alpha;
            }
            Bsdf::Mirror(r) => {
                b.kind = LaneBsdfKind::Mirror;
                b.reflectance = *r;
            }
            Bsdf::Dielectric(d) => {
                b.kind = LaneBsdfKind::Dielectric;
                b.eta = d.eta;
            }
        }
        b
    }
}

/// What the lane kernel reads of a mesh.
struct LaneMesh<'s> {
    mesh: &'s TriangleMesh,
    /// The mesh's vertex indices, three per triangle (`mesh.indices`, held here: one
    /// dependent load fewer per hit in the gather).
    indices: &'s [[u32; 3]],
    /// The vertex positions of a mesh with one time step (None: it deforms, and its
    /// corners are blended at the lane's time): a fixed mesh's corners are three loads,
    /// without the time-step lookup.
    positions: Option<&'s [Vec3]>,
    /// Per-vertex shading normals per time step, if the mesh has them.
    normals: Option<&'s [Vec<Vec3>]>,
    /// The BSDF: its kind always, its parameters where the material is constant.
    bsdf: LaneBsdf,
    /// The material, where its parameters are textured: looked up per hit (`maps`).
    textured: Option<&'s Material>,
    /// The material's normal or bump map.
    normal_map: Option<&'s NormalMap>,
    /// The mesh's texture coordinates (None: the default ones).
    uvs: Option<&'s [Vec2]>,
    /// Emitted radiance (zero where the mesh does not emit).
    emission: Rgb,
    emits: bool,
    two_sided: bool,
    /// Index of the mesh's first triangle light, for emitters that are lights.
    first_light: Option<u32>,
}

impl LaneMesh<'_> {
    /// The BSDF a textured material makes at `hit` (the mesh's constant one where it is
    /// not textured) and the shading normal its normal map makes (None without one), as
    /// [`crate::scene::Scene::interaction`] and [`super::Vertex::new`] make them: scalar,
    /// for the chunk's gather (texture lookups are loads that depend on each lane's data).
    /// `corners` and `normals` are the hit triangle's at the ray's time (in object space
    /// where the hit is an instance's, placed by `placement`), `cone_width` the path's ray
    /// cone's width at the hit (0 without MIP-mapping).
    #[allow(clippy::too_many_arguments)]
    fn maps(
        &self,
        state: &super::PathState,
        hit: &Hit,
        idx: [u32; 3],
        corners: [Vec3; 3],
        normals: [Vec3; 3],
        placement: Option<&Placement>,
        cone_width: f32,
    ) -> (LaneBsdf, Option<Vec3>) {
        let (b1, b2) = (hit.b1, hit.b2);
        let (uv, mut dpdu, mut dpdv) = surface_uv(self.uvs, idx, corners, b1, b2);
        let wo = -state.ray.d.normalize();
        let mut ns0 = match self.normals {
            Some(_) => interpolated_normal(normals, b1, b2),
            None => Vec3::ZERO,
        };
        let mut ng0 = winding_normal(corners);
        if let Some(placed) = placement {
            ng0 = placed.normal(ng0);
            ns0 = placed.normal(ns0);
            dpdu = placed.vector(dpdu);
            dpdv = placed.vector(dpdv);
        }
        let (ng, ns) = oriented_normals(ng0, ns0, || wo);
        let ns = self
            .normal_map
            .map(|map| map.shading_normal(ns, ng, uv, dpdu, dpdv));
        let bsdf = match self.textured {
            Some(material) => {
                let footprint = if state.cone_spread > 0.0 {
                    footprint(cone_width, wo.dot(ng), dpdu, dpdv)
                } else {
                    0.0
                };
                LaneBsdf::of(&material.bsdf(TextureLookup { uv, footprint }))
            }
            None => self.bsdf,
        };
        (bsdf, ns)
    }
}

/// A scene as the lane kernel shades it; [`LaneScene::new`] says whether it can.
pub struct LaneScene<'s> {
    scene: &'s Scene,
    /// Per scene mesh: how the lanes shade it.
    meshes: Vec<LaneMesh<'s>>,
    /// The lights, where the light choice is one loop across lanes ([`FixedLights`]).
    fixed_lights: Option<FixedLights>,
    /// Per instance, what of its placement is made once.
    placements: Vec<LanePlacement>,
    /// The multi-jittered sampler's pattern (of the render's `spp`), made once.
    pattern: Pattern,
}

/// Whether two keys hold the same scale and rotation, bit for bit.
fn same_bits(a: &Trs, b: &Trs) -> bool {
    let bits = |t: &Trs| {
        (
            t.scale.to_array().map(f32::to_bits),
            t.rotation.to_array().map(f32::to_bits),
        )
    };
    bits(a) == bits(b)
}

/// What the lane kernel makes once of an instance's placement.
enum LanePlacement {
    /// One transform: its placement.
    Fixed(Placement),
    /// Keys that share their scale and rotation: the first key's placement, whose
    /// translation each lane's time replaces (the bits of the whole placement at that
    /// time, since [`crate::motion::Trs::lerp`] keeps a shared scale and rotation as
    /// they are).
    Translating(Placement),
    /// Keys that turn or scale: placed at each lane's time.
    Moving,
}

/// A scene's lights where there are at most [`LANES`] and every one is a triangle that
/// never moves and exists over the whole shutter, chosen by power: their alias table and
/// shapes in arrays of [`LANES`] slots. A chunk then chooses its lanes' lights in one loop
/// across the lanes (loads from the slots without bounds checks; LLVM keeps this one
/// scalar) and blends each light into the lanes that chose it (one select per light,
/// masked vector stores), where other scenes' lights are loaded lane by lane through the
/// [`Light`] enum.
#[derive(Default)]
struct FixedLights {
    /// Lights in use (the slots past it are empty).
    count: u32,
    prob: Lanes<f32>,
    alias: Lanes<u32>,
    pmf: Lanes<f32>,
    c0: V3s,
    c1: V3s,
    c2: V3s,
    normal: V3s,
    area: Lanes<f32>,
    le: V3s,
    two_sided: Lanes<bool>,
}

impl FixedLights {
    /// The lights of `scene`, if they are at most [`LANES`] fixed triangles chosen by power.
    fn of(scene: &Scene) -> Option<FixedLights> {
        let ChoiceSampler::Power(power) = scene.lights.sampler() else {
            return None;
        };
        let n = scene.lights.triangle_count();
        if power.is_empty() || scene.lights.environment().is_some() || n > LANES {
            return None;
        }
        // Without an environment, the table has a slot per triangle light.
        debug_assert_eq!(power.table().slots().count(), n);
        let mut f = FixedLights {
            count: n as u32,
            ..FixedLights::default()
        };
        for (i, (prob, alias, pmf)) in power.table().slots().enumerate() {
            (f.prob[i], f.alias[i], f.pmf[i]) = (prob, alias, pmf);
        }
        for i in 0..n {
            let Some(Light::Triangle(t)) = scene.lights.get(i as u32) else {
                return None;
            };
            let always = scene.geometry.meshes[t.mesh as usize].time_range == (0.0, 1.0);
            let shape = t.fixed.filter(|_| always)?;
            let [c0, c1, c2] = shape.corners;
            f.c0.set(i, c0);
            f.c1.set(i, c1);
            f.c2.set(i, c2);
            f.normal.set(i, shape.n);
            f.area[i] = shape.area;
            f.le.set(i, t.radiance);
            f.two_sided[i] = t.two_sided;
        }
        Some(f)
    }

    /// The choice for the light number `u`: `(light, pmf, u remapped)`, as
    /// [`crate::light::Lights::choose`] makes it.
    #[inline(always)]
    fn choose(&self, u: f32) -> (u32, f32, f32) {
        // Indices below `count` ≤ LANES: the mask changes none, and drops the bounds checks.
        let slot = |i: u32| i as usize % LANES;
        let (i, pmf, ux) = alias_draw(
            self.count,
            u,
            |i| self.prob[slot(i)],
            |i| self.alias[slot(i)],
            |i| self.pmf[slot(i)],
        );
        (slot(i) as u32, pmf, ux)
    }
}

impl<'s> LaneScene<'s> {
    /// The lane kernel's view of `scene`: it shades the hits on every mesh, whatever its
    /// material, whether reached directly or through an instance.
    pub fn new(scene: &'s Scene) -> LaneScene<'s> {
        let g = &scene.geometry;
        let meshes: Vec<_> = g
            .meshes
            .iter()
            .zip(&scene.shading)
            .map(|(mesh, shading)| {
                let m = shading.material as usize;
                let material = &scene.materials[m];
                // A textured material's parameters are looked up per hit.
                let (bsdf, textured) = match material.constant_bsdf() {
                    Some(b) => (LaneBsdf::of(&b), None),
                    None => (
                        LaneBsdf::of_kind(LaneBsdfKind::of_material(material)),
                        Some(material),
                    ),
                };
                LaneMesh {
                    mesh,
                    indices: &mesh.indices,
                    positions: match mesh.keys.as_slice() {
                        [fixed] => Some(fixed),
                        _ => None,
                    },
                    normals: shading.normals.as_deref(),
                    bsdf,
                    textured,
                    normal_map: scene.surface_maps[m].normal.as_ref(),
                    uvs: shading.uvs.as_deref(),
                    emission: shading.emission.unwrap_or(Rgb::ZERO),
                    emits: shading.emission.is_some(),
                    two_sided: shading.two_sided,
                    first_light: shading.light_offset,
                }
            })
            .collect();
        let placements = g
            .instances
            .iter()
            .map(|i| match i.keys.as_slice() {
                [fixed] => LanePlacement::Fixed(fixed.placement()),
                // Bit for bit (not `==`, for which −0 is 0): `Trs::lerp` keeps a shared
                // scale and rotation as the earlier key holds them.
                [first, ..] if i.keys.iter().all(|k| same_bits(k, first)) => {
                    LanePlacement::Translating(first.placement())
                }
                _ => LanePlacement::Moving,
            })
            .collect();
        LaneScene {
            pattern: Pattern::new(scene.settings.spp),
            scene,
            meshes,
            fixed_lights: FixedLights::of(scene),
            placements,
        }
    }

    /// Instance `instance`'s placement at `time`, as the scene's hit reconstruction
    /// makes it ([`Scene::interaction`]).
    #[inline(always)]
    fn placement(&self, instance: u32, time: f32) -> Placement {
        let at_time = || self.scene.geometry.instances[instance as usize].transform_at(time);
        match &self.placements[instance as usize] {
            LanePlacement::Fixed(fixed) => *fixed,
            LanePlacement::Translating(first) => Placement {
                translation: at_time().translation,
                ..*first
            },
            LanePlacement::Moving => at_time().placement(),
        }
    }

    /// The kind of chunk the lanes shade `hit` in ([`LAMBERTIAN`], [`REFLECTIVE`],
    /// [`SPECULAR`]).
    #[inline(always)]
    fn chunk_kind(&self, hit: &Hit) -> u8 {
        self.meshes[hit.mesh as usize].bsdf.kind.chunk()
    }
}

/// A chunk's inputs, gathered from the paths and the scene.
#[derive(Default)]
struct Gathered {
    /// Lanes in use (the rest are padding).
    n: usize,
    /// The path may go on past this surface (within the depth limit).
    deep: Lanes<bool>,
    /// The ray's direction and (clamped) time.
    d: V3s,
    time: Lanes<f32>,
    b1: Lanes<f32>,
    b2: Lanes<f32>,
    /// The hit triangle's corners (in object space where `placed`).
    p0: V3s,
    p1: V3s,
    p2: V3s,
    /// The hit is an instance's, placed by `placement` (at the lane's time); whether any
    /// lane's is.
    placed: Lanes<bool>,
    placement: Placements,
    any_placed: bool,
    /// The hit triangle's vertex normals, where its mesh has them.
    has_normals: Lanes<bool>,
    n0: V3s,
    n1: V3s,
    n2: V3s,
    /// The shading normal a normal or bump map makes, where the material has one.
    mapped: Lanes<bool>,
    ns_mapped: V3s,
    beta: V3s,
    /// The BSDF ([`LaneBsdf`]; the kind flags all false: Lambertian).
    reflectance: V3s,
    glossy: Lanes<bool>,
    conductor: Lanes<bool>,
    mirror: Lanes<bool>,
    dielectric: Lanes<bool>,
    eta: Lanes<f32>,
    f0: V3s,
    alpha: Lanes<f32>,
    p_specular: Lanes<f32>,
    emission: V3s,
    emits: Lanes<bool>,
    two_sided: Lanes<bool>,
    /// Area and choice probability of the light the hit triangle is (area 0: none).
    own_area: Lanes<f32>,
    own_pmf: Lanes<f32>,
    prev_specular: Lanes<bool>,
    prev_pdf: Lanes<f32>,
    /// The previous vertex (its point), where there is one.
    has_prev: Lanes<bool>,
    prev_p: V3s,
    segment: Lanes<u32>,
    /// The ray cone's width at the hit (0 without MIP-mapping).
    cone_width: Lanes<f32>,
    /// The path's sampler seeds ([`crate::sampler::SampleSeeds`]) and vertex index, where
    /// the chunk draws its vertex numbers across lanes.
    sample_seed: Lanes<u64>,
    scramble_seed: Lanes<u32>,
    reversed_index: Lanes<u32>,
    vertex: Lanes<u32>,
    u_light: [Lanes<f32>; 2],
    u_roulette: Lanes<f32>,
    u_bsdf: [Lanes<f32>; 2],
    u_lobe: Lanes<f32>,
}

/// The surface points and frames of a chunk's hits (the scalar [`super::Vertex`] per lane).
#[derive(Default)]
struct Surfaces {
    p: V3s,
    p_error: V3s,
    /// Geometric normal by winding.
    ng: V3s,
    /// Geometric normal on the side shaded.
    ng_side: V3s,
    /// Shading frame.
    s: V3s,
    t: V3s,
    n: V3s,
    wo_local: V3s,
    wo_ng: Lanes<f32>,
    /// Emission the path gathers here, and whether there is any.
    emitted: V3s,
    emitted_any: Lanes<bool>,
}

/// The light each lane samples: its shape and radiance (`chosen` false: none), or for
/// the environment (`infinite`), its direction `wi` and density `pdf`, sampled already.
#[derive(Default)]
struct Chosen {
    chosen: Lanes<bool>,
    infinite: Lanes<bool>,
    /// The light point's first number, remapped after choosing the light with it
    /// ([`crate::light::Lights::sample`]; the second is `Gathered::u_light[1]`).
    u_point_x: Lanes<f32>,
    wi: V3s,
    pdf: Lanes<f32>,
    c0: V3s,
    c1: V3s,
    c2: V3s,
    n: V3s,
    area: Lanes<f32>,
    pmf: Lanes<f32>,
    le: V3s,
    two_sided: Lanes<bool>,
    /// Under a spatial light choice, each light's weight at each lane's receiver
    /// (`weights[light][lane]`) and their sum per lane.
    weights: [Lanes<f32>; SPATIAL_MAX_LIGHTS],
    total: Lanes<f32>,
}

/// What shading a chunk decided.
#[derive(Default)]
struct Shaded {
    shadow: Lanes<bool>,
    /// The shadow ray (made by [`crate::spawn`]) and its extent.
    shadow_ray: Rays,
    shadow_t_max: Lanes<f32>,
    contribution: V3s,
    /// The path goes on with the ray `next`, throughput `beta`, and the sampled lobe's
    /// pdf and kind (`specular`: a delta lobe).
    alive: Lanes<bool>,
    /// The throughput stopped being finite (the sample is discarded).
    fault: Lanes<bool>,
    beta: V3s,
    pdf: Lanes<f32>,
    specular: Lanes<bool>,
    next: Rays,
}

/// Bytes of the chunk scratch [`shade_lanes`] works in.
pub(super) const CHUNK_BYTES: usize = std::mem::size_of::<Chunk>();

/// The chunk state [`shade_lanes`] reuses from chunk to chunk and step to step: made once
/// per tile (zeroing it per step measured 4.4 % of a Cornell render's instructions, and
/// per chunk 2 % of its time). Every chunk writes each field its first `n` lanes read; the
/// lanes past `n` keep stale values of earlier chunks, which the loops compute on and the
/// write-back never reads.
#[derive(Default)]
pub(super) struct Chunk {
    g: Gathered,
    sf: Surfaces,
    ch: Chosen,
    out: Shaded,
}

/// Shades the live paths `live` (their hits `hits`; their vertex numbers drawn across each
/// chunk's lanes where `draw_across`, else per path) of one step: escaped paths gather the
/// environment, and the hits the lanes cover ([`LaneScene`]) are shaded in chunks of
/// [`LANES`]: emission is added to the paths, the NEE shadow rays are queued in
/// `shadows`, and the paths that go on are pushed to `next_live` with their next ray.
/// The same state changes as the per-path steps ([`super::escaped`], [`super::emission`],
/// [`super::next_event`], [`super::scatter`]) make, bit for bit. `c` is the chunk scratch,
/// made once per tile ([`Chunk`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn shade_lanes<B: MaterialModel>(
    ls: &LaneScene,
    paths: &mut [Lane],
    live: &[u32],
    hits: &[Option<Hit>],
    draw_across: bool,
    shadows: &mut ShadowQueue,
    next_live: &mut LivePaths,
    c: &mut Chunk,
) {
    // The positions of the hits waiting for a chunk, by chunk kind.
    let mut chunks = [[0u32; LANES]; CHUNK_KINDS];
    let mut filled = [0usize; CHUNK_KINDS];
    for (j, hit) in hits.iter().enumerate() {
        let Some(hit) = hit else {
            // A ray that escapes ends its path, gathering the environment's light.
            super::escaped(ls.scene, &mut paths[live[j] as usize].state);
            continue;
        };
        // The Lambertian-only kernel is chosen only for scenes whose materials are all
        // Lambertian (`SceneFeatures::diffuse_only`), and compiles no other chunk kind.
        let kind = ls.chunk_kind(hit);
        debug_assert!(!B::LAMBERTIAN_ONLY || kind == LAMBERTIAN);
        let kind = if B::LAMBERTIAN_ONLY { LAMBERTIAN } else { kind };
        let (chunk, n) = (&mut chunks[kind as usize], &mut filled[kind as usize]);
        chunk[*n] = j as u32;
        *n += 1;
        if *n == LANES {
            flush::<B>(
                ls,
                paths,
                live,
                hits,
                draw_across,
                kind,
                chunk,
                c,
                shadows,
                next_live,
            );
            *n = 0;
        }
    }
    for (kind, (chunk, &n)) in chunks.iter().zip(&filled).enumerate() {
        if n > 0 {
            let chunk = &chunk[..n];
            flush::<B>(
                ls,
                paths,
                live,
                hits,
                draw_across,
                kind as u8,
                chunk,
                c,
                shadows,
                next_live,
            );
        }
    }
}

/// Shades a full or final chunk of chunk kind `kind` with its kind's kernel and writes it
/// back. A function, not a closure: a closure is compiled on
/// its own, without the instruction set of the per-ISA kernel that calls it, and as one
/// the lane loops ran in baseline code (the bunny at 32 spp, 1 thread, one alternated run:
/// 2.04 s, against 1.97 s shading per path and 1.40 s for the previous commit).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn flush<B: MaterialModel>(
    ls: &LaneScene,
    paths: &mut [Lane],
    live: &[u32],
    hits: &[Option<Hit>],
    draw_across: bool,
    kind: u8,
    chunk: &[u32],
    c: &mut Chunk,
    shadows: &mut ShadowQueue,
    next_live: &mut LivePaths,
) {
    // `B::LAMBERTIAN_ONLY` is a constant after monomorphisation: the Lambertian-only
    // kernel compiles no chunk of the other kinds (the release build of renderer and CLI:
    // 85.3 s against 89.4 s when that was one chunk of all lobes).
    match kind {
        REFLECTIVE if !B::LAMBERTIAN_ONLY => {
            shade_chunk::<REFLECTIVE>(ls, paths, live, hits, draw_across, chunk, c)
        }
        SPECULAR if !B::LAMBERTIAN_ONLY => {
            shade_chunk::<SPECULAR>(ls, paths, live, hits, draw_across, chunk, c)
        }
        _ => shade_chunk::<LAMBERTIAN>(ls, paths, live, hits, draw_across, chunk, c),
    }
    write_back(paths, live, chunk, c, shadows, next_live);
}

/// Shades the chunk of hits at positions `chunk` of `live` into `c` (the vertex numbers
/// drawn across its lanes where `draw_across`, else per path), with the lobes of chunk
/// kind `KIND`.
#[inline(always)]
fn shade_chunk<const KIND: u8>(
    ls: &LaneScene,
    paths: &mut [Lane],
    live: &[u32],
    hits: &[Option<Hit>],
    draw_across: bool,
    chunk: &[u32],
    c: &mut Chunk,
) {
    let settings = &ls.scene.settings;
    let g = &mut c.g;
    g.n = chunk.len();
    gather::<KIND>(ls, paths, live, hits, chunk, g);
    if draw_across {
        // Lambertian chunks read no lobe number, and chunks whose paths roulette cannot
        // end here (every path of a step has come as far: in all steps before the
        // roulette depth) no roulette number.
        let roulette = RouletteRule::of(settings);
        let rouletted = (0..g.n).any(|k| g.deep[k] & roulette.may_end(g.segment[k] + 1));
        match (KIND == LAMBERTIAN, rouletted) {
            (true, false) => draw_numbers::<false, false>(settings, ls.pattern, g),
            (true, true) => draw_numbers::<false, true>(settings, ls.pattern, g),
            (false, false) => draw_numbers::<true, false>(settings, ls.pattern, g),
            (false, true) => draw_numbers::<true, true>(settings, ls.pattern, g),
        }
    } else {
        for (k, &j) in chunk.iter().enumerate() {
            if g.deep[k] {
                let lane = &mut paths[live[j as usize] as usize];
                let u = lane.sampler.vertex(lane.state.vertex());
                set_numbers(g, k, u.to_array());
            }
        }
    }
    // Chunks without an instance's hit skip the placement's arithmetic.
    match c.g.any_placed {
        true => reconstruct::<KIND, true>(settings, &c.g, &mut c.sf),
        false => reconstruct::<KIND, false>(settings, &c.g, &mut c.sf),
    }
    // Delta lobes are not lit by light sampling.
    if settings.integrator != IntegratorKind::Bsdf && KIND != SPECULAR {
        choose::<KIND>(ls, &c.g, &c.sf, &mut c.ch);
    }
    shade::<KIND>(settings, &c.g, &c.sf, &c.ch, &mut c.out);
}

/// Sets lane `k`'s vertex numbers, given in [`crate::sampler::VertexSamples::to_array`]'s
/// order.
#[inline(always)]
fn set_numbers(g: &mut Gathered, k: usize, u: [f32; 6]) {
    [
        g.u_light[0][k],
        g.u_light[1][k],
        g.u_roulette[k],
        g.u_bsdf[0][k],
        g.u_bsdf[1][k],
        g.u_lobe[k],
    ] = u;
}

/// Draws every lane's vertex numbers from its gathered seeds, one loop across lanes (the
/// sampler's hashing in SIMD: the same bits as per path); the lobe number only where
/// `LOBE` (a Lambertian chunk reads none), the roulette number only where `ROULETTE` (no
/// lane's roulette survival is below 1 without it: `shade` does not read it). Padding
/// lanes draw from stale seeds, harmlessly: nothing reads them. The multi-jittered
/// sampler's walking form (patterns whose lengths are not powers of two) draws all six
/// numbers, for the first `g.n` lanes only.
#[inline(always)]
fn draw_numbers<const LOBE: bool, const ROULETTE: bool>(
    settings: &RenderSettings,
    pattern: Pattern,
    g: &mut Gathered,
) {
    match settings.sampler {
        SamplerKind::Sobol => {
            for k in 0..LANES {
                let (seed, index) = (g.scramble_seed[k], g.reversed_index[k]);
                let u = sobol_vertex::<LOBE, ROULETTE>(seed, index, g.vertex[k]);
                set_numbers(g, k, u);
            }
        }
        SamplerKind::Multijitter => {
            if pattern.is_power_of_two() {
                for k in 0..LANES {
                    let seeds = (g.scramble_seed[k], g.reversed_index[k]);
                    let u =
                        multijitter_vertex::<LOBE, ROULETTE, false>(seeds, pattern, g.vertex[k]);
                    set_numbers(g, k, u);
                }
            } else {
                // Out of line: inlined into every chunk kind's kernel, the walking forms
                // made the test build's largest unit 1.43× as long.
                for k in 0..g.n {
                    let seeds = (g.scramble_seed[k], g.reversed_index[k]);
                    set_numbers(
                        g,
                        k,
                        multijitter_vertex_walking(seeds, pattern, g.vertex[k]),
                    );
                }
            }
        }
        SamplerKind::Independent => {
            for k in 0..LANES {
                let u = independent_vertex::<LOBE, ROULETTE>(g.sample_seed[k], g.vertex[k]);
                set_numbers(g, k, u);
            }
        }
    }
}

/// Writes a shaded chunk's decisions (`c`, for the hits at positions `chunk` of `live`)
/// into the paths, the shadow queue and the next step's live list.
#[inline(always)]
fn write_back(
    paths: &mut [Lane],
    live: &[u32],
    chunk: &[u32],
    c: &Chunk,
    shadows: &mut ShadowQueue,
    next_live: &mut LivePaths,
) {
    let (g, sf, out) = (&c.g, &c.sf, &c.out);
    for (k, &j) in chunk.iter().enumerate() {
        let i = live[j as usize];
        let state = &mut paths[i as usize].state;
        if sf.emitted_any[k] {
            state.l += sf.emitted.get(k);
        }
        if out.shadow[k] {
            let q = ShadowQuery {
                ray: out.shadow_ray.get(k),
                t_max: out.shadow_t_max[k],
                contribution: out.contribution.get(k),
            };
            shadows.push(i, &q);
        }
        if out.fault[k] {
            state.fault = Some(PathFault::NonFiniteThroughput);
        }
        if out.alive[k] {
            state.beta = out.beta.get(k);
            state.prev_specular = out.specular[k];
            state.prev_pdf = out.pdf[k];
            state.cone_width = g.cone_width[k];
            state.segment += 1;
            // Pushed from the lanes, not read back from the path just written.
            let next = out.next.get(k);
            state.ray = next;
            next_live.push(i, &next);
            // The normal on the side lit, as `PathState::prev_sp` keeps it. Stored after
            // the push, whose branch parts these stores from those above: together, LLVM
            // loaded their 16 floats from 16 lists with two AVX-512 gathers, slower than
            // the scalar loads (the Cornell box, 1 thread: 6 % of Ember's own time on the
            // instructions after them).
            state.prev_sp = Some(SurfacePoint {
                p: sf.p.get(k),
                p_error: sf.p_error.get(k),
                n: sf.ng_side.get(k),
            });
        }
    }
}

/// Loads a chunk's paths, hits and hit triangles into `g` (scalar: the loads depend on
/// each lane's data); the BSDF parameters chunk kind `KIND` reads.
#[inline(always)]
fn gather<const KIND: u8>(
    ls: &LaneScene,
    paths: &[Lane],
    live: &[u32],
    hits: &[Option<Hit>],
    chunk: &[u32],
    g: &mut Gathered,
) {
    let max_depth = ls.scene.settings.max_depth;
    let (lights, geometry) = (&ls.scene.lights, &ls.scene.geometry);
    g.any_placed = false;
    for (k, &j) in chunk.iter().enumerate() {
        let lane = &paths[live[j as usize] as usize];
        let state = &lane.state;
        let seeds = lane.sampler.seeds();
        g.sample_seed[k] = seeds.sample_seed;
        g.scramble_seed[k] = seeds.scramble_seed;
        g.reversed_index[k] = seeds.reversed_index;
        g.vertex[k] = state.vertex();
        // `shade_lanes` puts covered hits only into a chunk.
        let hit = hits[j as usize].as_ref().expect("a chunk's rays hit");
        let mesh = &ls.meshes[hit.mesh as usize];
        let idx = mesh.indices[hit.prim as usize];
        let time = state.ray.clamped_time();
        g.deep[k] = state.segment < max_depth;
        g.d.set(k, state.ray.d);
        g.time[k] = time;
        g.b1[k] = hit.b1;
        g.b2[k] = hit.b2;
        // At the lane's time, as the scene's hit reconstruction takes them.
        let [p0, p1, p2] = match mesh.positions {
            Some(v) => [v[idx[0] as usize], v[idx[1] as usize], v[idx[2] as usize]],
            None => mesh.mesh.triangle_at(hit.prim, time),
        };
        g.p0.set(k, p0);
        g.p1.set(k, p1);
        g.p2.set(k, p2);
        let placement = hit.instance.map(|i| ls.placement(i, time));
        g.placed[k] = placement.is_some();
        g.any_placed |= placement.is_some();
        if let Some(placed) = &placement {
            g.placement.set(k, placed);
        }
        g.has_normals[k] = mesh.normals.is_some();
        let mut normals = [Vec3::ZERO; 3];
        if let Some(keys) = mesh.normals {
            let key = mesh.mesh.key_at(time);
            normals = idx.map(|i| vertex_at(keys, key, i));
            g.n0.set(k, normals[0]);
            g.n1.set(k, normals[1]);
            g.n2.set(k, normals[2]);
        }
        // The cone carried to the hit, as `Vertex::new` does.
        g.cone_width[k] = if state.cone_spread > 0.0 {
            state.cone_width + state.cone_spread * hit.t * state.ray.d.length()
        } else {
            0.0
        };
        g.beta.set(k, state.beta);
        let (bsdf, mapped_normal) = if mesh.textured.is_some() | mesh.normal_map.is_some() {
            let corners = [p0, p1, p2];
            let placement = placement.as_ref();
            mesh.maps(
                state,
                hit,
                idx,
                corners,
                normals,
                placement,
                g.cone_width[k],
            )
        } else {
            (mesh.bsdf, None)
        };
        g.mapped[k] = mapped_normal.is_some();
        if let Some(ns) = mapped_normal {
            g.ns_mapped.set(k, ns);
        }
        g.reflectance.set(k, bsdf.reflectance);
        if KIND != LAMBERTIAN {
            g.glossy[k] = bsdf.kind == LaneBsdfKind::Glossy;
            g.conductor[k] = bsdf.kind == LaneBsdfKind::Conductor;
            g.mirror[k] = bsdf.kind == LaneBsdfKind::Mirror;
            g.f0.set(k, bsdf.f0);
            g.alpha[k] = bsdf.alpha;
            g.p_specular[k] = bsdf.p_specular;
        }
        if KIND == SPECULAR {
            g.dielectric[k] = bsdf.kind == LaneBsdfKind::Dielectric;
            g.eta[k] = bsdf.eta;
        }
        g.emission.set(k, mesh.emission);
        g.emits[k] = mesh.emits;
        g.two_sided[k] = mesh.two_sided;
        g.prev_specular[k] = state.prev_specular;
        g.prev_pdf[k] = state.prev_pdf;
        g.segment[k] = state.segment;
        g.has_prev[k] = state.prev_sp.is_some();
        g.own_area[k] = 0.0;
        g.own_pmf[k] = 0.0;
        if let Some(from) = &state.prev_sp {
            g.prev_p.set(k, from.p);
            // The light this triangle is, for the MIS weight of its emission.
            if let (true, Some(first)) = (mesh.emits, mesh.first_light) {
                let light = first + hit.prim;
                if let Some(Light::Triangle(t)) = lights.get(light) {
                    g.own_area[k] = t.shape(geometry, time).area;
                    g.own_pmf[k] = lights.choice_pmf(from, light);
                }
            }
        }
    }
}

/// Hit reconstruction, the side shaded, the shading frame and emission, across lanes
/// ([`crate::scene::Scene::interaction`], [`super::Vertex::new`], [`super::emission`]) for
/// a chunk of kind `KIND`; `PLACED`: some of its hits are instances', placed from object
/// space. No switch and no conditional store in the loop: LLVM vectorises only loops
/// whose branches become selects.
#[inline(always)]
fn reconstruct<const KIND: u8, const PLACED: bool>(
    settings: &RenderSettings,
    g: &Gathered,
    sf: &mut Surfaces,
) {
    let mode = settings.integrator;
    let (bsdf_only, nee_only) = (mode == IntegratorKind::Bsdf, mode == IntegratorKind::Nee);
    for k in 0..LANES {
        let corners = [g.p0.get(k), g.p1.get(k), g.p2.get(k)];
        let d = g.d.get(k);
        let (p, p_error) = hit_point(corners, g.b1[k], g.b2[k]);
        let ns0 = interpolated_normal([g.n0.get(k), g.n1.get(k), g.n2.get(k)], g.b1[k], g.b2[k]);
        let ns0 = if g.has_normals[k] { ns0 } else { Vec3::ZERO };
        let ng0 = winding_normal(corners);
        // An instance's hit, placed as `Scene::interaction` places it (selects of values
        // every lane computed).
        let (p, p_error, ng0, ns0) = if PLACED {
            let placed = g.placement.get(k);
            let (pw, pw_error) = placed.point_with_error(p, p_error);
            let (ngw, nsw) = (placed.normal(ng0), placed.normal(ns0));
            match g.placed[k] {
                true => (pw, pw_error, ngw, nsw),
                false => (p, p_error, ng0, ns0),
            }
        } else {
            (p, p_error, ng0, ns0)
        };
        let wo = -d.normalize();
        let (ng, ns) = oriented_normals(ng0, ns0, || wo);
        // A normal map's normal, made in the gather from the same `ns`.
        let ns = if g.mapped[k] { g.ns_mapped.get(k) } else { ns };
        // Reflective surfaces are shaded on the side the path arrives from; a dielectric
        // on its own (`Bsdf::facing`).
        let glass = KIND == SPECULAR && g.dielectric[k];
        let flip = (wo.dot(ng) < 0.0) & !glass;
        let ng_side = if flip { -ng } else { ng };
        let frame = Frame::from_normal(if flip { -ns } else { ns });
        sf.p.set(k, p);
        sf.p_error.set(k, p_error);
        sf.ng.set(k, ng);
        sf.ng_side.set(k, ng_side);
        sf.s.set(k, frame.s);
        sf.t.set(k, frame.t);
        sf.n.set(k, frame.n);
        sf.wo_local.set(k, frame.to_local(wo));
        sf.wo_ng[k] = wo.dot(ng_side);
        // Emission, weighted against light sampling.
        let le = g.emission.get(k);
        // `&` and `|`, and selects of values every lane computed (see the module doc).
        let lit = g.emits[k] & (g.two_sided[k] | (wo.dot(ng) > 0.0));
        let light_pdf = solid_angle_pdf(g.own_pmf[k], g.own_area[k], g.prev_p.get(k), p, ng);
        let mis_w = power_heuristic(1.0, g.prev_pdf[k], 1.0, light_pdf);
        let after_bsdf = if g.has_prev[k] { mis_w } else { 1.0 };
        let after_bsdf = if nee_only { 0.0 } else { after_bsdf };
        let w = if g.prev_specular[k] | bsdf_only {
            1.0
        } else {
            after_bsdf
        };
        sf.emitted.set(k, g.beta.get(k) * le * w);
        sf.emitted_any[k] = lit & (le != Rgb::ZERO);
    }
}

/// Picks each deep lane's light: across lanes for [`FixedLights`], else lane by lane (the
/// choice reads the light table). Mirror lanes sample no light (a delta BSDF is not lit
/// by light sampling). A spatial choice weighs the lights first, across lanes: one light
/// for 16 lanes per vector, where the per-path choice weighs one lane's 16 light slots,
/// most of them empty (the same bits).
#[inline(always)]
fn choose<const KIND: u8>(ls: &LaneScene, g: &Gathered, sf: &Surfaces, ch: &mut Chosen) {
    let (lights, geometry) = (&ls.scene.lights, &ls.scene.geometry);
    let spatial = match lights.sampler() {
        ChoiceSampler::Spatial(s) => Some(s),
        ChoiceSampler::Power(_) => None,
    };
    if let Some(fixed) = &ls.fixed_lights {
        // Every lane computes its choice; the lanes that sample none (past the chunk's end,
        // at the depth limit, on a mirror) are marked so.
        let mut chosen_light = [0u32; LANES];
        for (k, light) in chosen_light.iter_mut().enumerate() {
            let (i, pmf, ux) = fixed.choose(g.u_light[0][k]);
            let mirror = KIND != LAMBERTIAN && g.mirror[k];
            *light = i;
            ch.pmf[k] = pmf;
            ch.u_point_x[k] = ux;
            ch.chosen[k] = (k < g.n) & g.deep[k] & !mirror;
            ch.infinite[k] = false;
        }
        // Each light is loaded into the lanes that chose it: per light one select across
        // the lanes (vector blends), where loads by each lane's index stay scalar.
        for j in 0..fixed.count {
            let f = |v: &V3s| v.get(j as usize);
            let (c0, c1, c2, n, le) = (
                f(&fixed.c0),
                f(&fixed.c1),
                f(&fixed.c2),
                f(&fixed.normal),
                f(&fixed.le),
            );
            let (area, two_sided) = (fixed.area[j as usize], fixed.two_sided[j as usize]);
            for (k, &light) in chosen_light.iter().enumerate() {
                let here = light == j;
                ch.c0.set_where(k, here, c0);
                ch.c1.set_where(k, here, c1);
                ch.c2.set_where(k, here, c2);
                ch.n.set_where(k, here, n);
                ch.le.set_where(k, here, le);
                ch.area[k] = if here { area } else { ch.area[k] };
                ch.two_sided[k] = if here { two_sided } else { ch.two_sided[k] };
            }
        }
        return;
    }
    if let Some(s) = spatial {
        for (l, weights) in ch.weights[..s.count()].iter_mut().enumerate() {
            for (k, w) in weights.iter_mut().enumerate() {
                let receiver = SurfacePoint {
                    p: sf.p.get(k),
                    p_error: Vec3::ZERO,
                    n: sf.ng.get(k),
                };
                *w = s.weight(l, &receiver);
            }
        }
        for k in 0..LANES {
            ch.total[k] = s.total(|l| ch.weights[l][k]);
        }
    }
    for k in 0..g.n {
        ch.chosen[k] = false;
        ch.infinite[k] = false;
        if !g.deep[k] || (KIND != LAMBERTIAN && g.mirror[k]) {
            continue;
        }
        let receiver = SurfacePoint {
            p: sf.p.get(k),
            p_error: sf.p_error.get(k),
            n: sf.ng.get(k),
        };
        let u = g.u_light[0][k];
        let choice = match spatial {
            Some(s) => s.pick(|l| ch.weights[l][k], ch.total[k], u),
            None => lights.choose(&receiver, u),
        };
        let Some((i, pmf, ux)) = choice else {
            continue;
        };
        ch.u_point_x[k] = ux;
        let u = Vec2::new(ux, g.u_light[1][k]);
        let t = match lights.get(i) {
            Some(Light::Triangle(t)) => t,
            Some(Light::Environment(e)) => {
                // Sampled here, per lane: a map's sampling searches its distribution.
                let s = e.sample(pmf, u, sf.ng_side.get(k));
                ch.chosen[k] = s.pdf > 0.0 && s.pdf.is_finite();
                ch.infinite[k] = true;
                ch.wi.set(k, s.wi);
                ch.pdf[k] = s.pdf;
                ch.le.set(k, s.le);
                continue;
            }
            None => continue,
        };
        // An emitter that exists only during part of the shutter lights nothing at
        // other times; a moving one is sampled in its shape at the lane's time.
        let time = g.time[k];
        if !geometry.meshes[t.mesh as usize].exists_at(time) {
            continue;
        }
        let TriangleShape { corners, n, area } = t.shape(geometry, time);
        ch.chosen[k] = true;
        ch.infinite[k] = false;
        ch.c0.set(k, corners[0]);
        ch.c1.set(k, corners[1]);
        ch.c2.set(k, corners[2]);
        ch.n.set(k, n);
        ch.area[k] = area;
        ch.pmf[k] = pmf;
        ch.le.set(k, t.radiance);
        ch.two_sided[k] = t.two_sided;
    }
}

/// `v` with its `z` negated where `flip` (into or out of the mirrored frame).
#[inline(always)]
fn flip_z(v: Vec3, flip: bool) -> Vec3 {
    if flip {
        Vec3::new(v.x, v.y, -v.z)
    } else {
        v
    }
}

/// The values of a lane whose BSDF sampled nothing (computed on and masked out).
const NO_SAMPLE: BsdfSample = BsdfSample {
    f: Rgb::ZERO,
    wi: Vec3::Z,
    pdf: 0.0,
    specular: false,
    transmission: false,
};

/// A lane's BSDF: `f` and pdf at (`wo_up`, `wi_up`), both in the mirrored frame where
/// `wo_up.z ≥ 0` ([`Bsdf::eval`], [`Bsdf::pdf`] after their `upper`), for a chunk of kind
/// `KIND` other than [`SPECULAR`] (whose lobes have none): Lambertian, or every reflective
/// lobe.
#[inline(always)]
fn eval_pdf<const KIND: u8>(g: &Gathered, k: usize, wo_up: Vec3, wi_up: Vec3) -> (Rgb, f32) {
    let diffuse = Diffuse {
        reflectance: g.reflectance.get(k),
    };
    let (f_d, pdf_d) = (diffuse.eval(wo_up, wi_up), diffuse.pdf(wo_up, wi_up));
    if KIND == LAMBERTIAN {
        return (f_d, pdf_d);
    }
    let ggx = RoughConductor {
        f0: g.f0.get(k),
        alpha: g.alpha[k],
    };
    let (f_s, pdf_s) = (ggx.eval(wo_up, wi_up), ggx.pdf(wo_up, wi_up));
    let ps = g.p_specular[k];
    // Selects from the last kind to the first (glossy wins), not an `else if` chain that
    // would load a kind's flag only where the previous one is false (see `reconstruct`).
    let v = if g.mirror[k] {
        (Rgb::ZERO, 0.0)
    } else {
        (f_d, pdf_d)
    };
    let v = if g.conductor[k] { (f_s, pdf_s) } else { v };
    if g.glossy[k] {
        (f_d + f_s, ps * pdf_s + (1.0 - ps) * pdf_d)
    } else {
        v
    }
}

/// A lane's BSDF sample in the mirrored frame ([`Bsdf::sample`] between its flips; for a
/// dielectric, which is not mirrored, in the shading frame) and whether there is one,
/// with the lobes of chunk kind `KIND`. Every lobe of the kind is sampled in every lane
/// and the lane's own is selected. Samples travel as (sample, valid) pairs whose values
/// are always set, not as `Option`s: a None leaves its payload unset, and selecting
/// between such values makes LLVM carry the payload from one lane to the next, which
/// stops it vectorising the loop.
#[inline(always)]
fn bsdf_sample<const KIND: u8>(g: &Gathered, k: usize, wo_up: Vec3) -> (BsdfSample, bool) {
    let s_m = (mirror_sample(g.reflectance.get(k), wo_up), true);
    if KIND == SPECULAR {
        let glass = SmoothDielectric { eta: g.eta[k] }.sample_always(wo_up, g.u_lobe[k]);
        return if g.dielectric[k] { glass } else { s_m };
    }
    let u = Vec2::new(g.u_bsdf[0][k], g.u_bsdf[1][k]);
    let diffuse = Diffuse {
        reflectance: g.reflectance.get(k),
    };
    let s_d = diffuse.sample(wo_up, u);
    let s_d = (s_d.unwrap_or(NO_SAMPLE), s_d.is_some());
    if KIND == LAMBERTIAN {
        return s_d;
    }
    let ggx = RoughConductor {
        f0: g.f0.get(k),
        alpha: g.alpha[k],
    };
    let s_s = ggx.sample_always(wo_up, u);
    // Glossy: one lobe chosen by the lobe number, weighted by the mixture
    // (`Glossy::sample`), evaluated in every lane.
    let ps = g.p_specular[k];
    let (lobe, lobe_valid) = if g.u_lobe[k] < ps { s_s } else { s_d };
    let (f, pdf) = eval_pdf::<REFLECTIVE>(g, k, wo_up, lobe.wi);
    let s_g = (BsdfSample { f, pdf, ..lobe }, lobe_valid & (pdf > 0.0));
    // Selects from the last kind to the first, as in `eval_pdf`.
    let s = if g.mirror[k] { s_m } else { s_d };
    let s = if g.conductor[k] { s_s } else { s };
    if g.glossy[k] {
        s_g
    } else {
        s
    }
}

/// Next-event estimation, BSDF sampling and roulette across lanes ([`super::next_event`]
/// and [`super::scatter`] with the lobes of chunk kind `KIND`; no light sampling in a
/// [`SPECULAR`] chunk). Every lane computes every value and the masks say which count,
/// so the loop has no branch LLVM cannot turn into a select.
#[inline(always)]
fn shade<const KIND: u8>(
    settings: &RenderSettings,
    g: &Gathered,
    sf: &Surfaces,
    ch: &Chosen,
    out: &mut Shaded,
) {
    let mis = settings.integrator == IntegratorKind::Mis;
    let roulette = RouletteRule::of(settings);
    let nowhere = SurfacePoint {
        p: Vec3::ZERO,
        p_error: Vec3::ZERO,
        n: Vec3::ZERO,
    };
    for k in 0..LANES {
        let frame = Frame {
            s: sf.s.get(k),
            t: sf.t.get(k),
            n: sf.n.get(k),
        };
        let sp = SurfacePoint {
            p: sf.p.get(k),
            p_error: sf.p_error.get(k),
            n: sf.ng.get(k),
        };
        let wo_local = sf.wo_local.get(k);
        let (ng_side, wo_ng) = (sf.ng_side.get(k), sf.wo_ng[k]);
        let beta = g.beta.get(k);
        // Two-sided: a `wo` below the shading surface (a shading normal tilted away from
        // the viewer) is shaded with both directions mirrored, as the BSDFs' `upper` does;
        // a dielectric has two sides of its own.
        let glass = KIND == SPECULAR && g.dielectric[k];
        let flip = (wo_local.z < 0.0) & !glass;
        let wo_up = flip_z(wo_local, flip);
        let time = g.time[k];
        if KIND == SPECULAR {
            out.shadow[k] = false;
        } else {
            // Next-event estimation.
            let shape = TriangleShape {
                corners: [ch.c0.get(k), ch.c1.get(k), ch.c2.get(k)],
                n: ch.n.get(k),
                area: ch.area[k],
            };
            let u_light = Vec2::new(ch.u_point_x[k], g.u_light[1][k]);
            let sample = shape.sample_from(sp.p, u_light, ch.pmf[k], ch.two_sided[k]);
            let infinite = ch.infinite[k];
            // `|` and `&` throughout, as in `reconstruct`.
            let sampled_light = sample.is_some() | infinite;
            let (lp, wi, pdf) = sample.unwrap_or((nowhere, Vec3::ZERO, 0.0));
            let (wi, pdf) = if infinite {
                (ch.wi.get(k), ch.pdf[k])
            } else {
                (wi, pdf)
            };
            let wi_local = frame.to_local(wi);
            let (f, bsdf_pdf) = eval_pdf::<KIND>(g, k, wo_up, flip_z(wi_local, flip));
            let valid = wi.dot(ng_side) * wo_ng > 0.0;
            // The shadow ray: to the light's point, or towards the environment.
            let (shadow_ray, t_max) = sp.spawn_shadow_ray(&lp, wi, infinite, time);
            let w = if mis {
                power_heuristic(1.0, pdf, 1.0, bsdf_pdf)
            } else {
                1.0
            };
            out.shadow[k] = g.deep[k]
                & ch.chosen[k]
                & sampled_light
                & (pdf > 0.0)
                & pdf.is_finite()
                & (f != Rgb::ZERO)
                & valid;
            out.shadow_ray.set(k, &shadow_ray);
            out.shadow_t_max[k] = t_max;
            out.contribution
                .set(k, beta * f * ch.le.get(k) * (wi_local.z.abs() * w / pdf));
        }
        // BSDF sampling (none for a `wo` in the shading plane, as `Bsdf::sample`).
        let (bs, sampled) = bsdf_sample::<KIND>(g, k, wo_up);
        let sampled = sampled & (wo_local.z != 0.0);
        let wi = frame.from_local(flip_z(bs.wi, flip));
        // On the side its lobe says (`Vertex::valid`): only a dielectric transmits.
        let wi_ng = wi.dot(ng_side) * wo_ng;
        let transmission = KIND == SPECULAR && bs.transmission;
        let sampled = sampled
            & if transmission {
                wi_ng < 0.0
            } else {
                wi_ng > 0.0
            };
        let next = beta * bs.weight();
        let finite = next.is_finite();
        // Roulette, on the segment count the path goes on with.
        let q = roulette.survival(g.segment[k] + 1, next);
        let survives = (q >= 1.0) | (g.u_roulette[k] < q);
        out.fault[k] = g.deep[k] & sampled & !finite;
        out.alive[k] = g.deep[k] & sampled & finite & (next != Rgb::ZERO) & survives;
        out.beta.set(k, if q < 1.0 { next / q } else { next });
        out.pdf[k] = bs.pdf;
        out.specular[k] = bs.specular;
        out.next.set(k, &sp.spawn_ray(wi, time));
    }
}
