//! The lane kernel: the shading of one wavefront step, [`LANES`] paths at a time in SIMD
//! lanes, for the scenes it covers ([`LaneScene`]: meshes, still or deforming over the
//! shutter, with or without shading normals; constant Lambertian materials; area lights
//! and any environment; no instances).
//!
//! A step's live paths are shaded in chunks of [`LANES`]. Each chunk is gathered into
//! structure-of-arrays form (one array per coordinate: the hit triangles' corners, the
//! rays, the throughputs, the vertex numbers), shaded by loops over lanes whose bodies are
//! the scalar estimator's own functions (hit reconstruction, the light's point sampling,
//! the cosine warp, the ray offsets, MIS, roulette), and scattered back into the paths.
//! Those bodies are plain float arithmetic without calls or data-dependent loads, so LLVM
//! vectorises the loops in whichever instruction set the wavefront kernel was compiled
//! for (16 lanes: one AVX-512 register, two AVX2 ones), and every lane computes the bits
//! the per-path code computes: the image is the path engine's. Branches become masks;
//! only the loads that depend on a lane's data (the triangle, the chosen light) are
//! gathered in scalar loops.
//!
//! Conventions are the estimator's ([`super`]): world-space directions, `_local` in the
//! shading frame, solid-angle pdfs.

use super::wavefront::Lane;
use super::{PathFault, RouletteRule, ShadowQuery};
use crate::bsdf::Bsdf;
use crate::geometry::{vertex_at, Hit, Ray, TriangleMesh};
use crate::interaction::{hit_point, winding_normal};
use crate::light::{solid_angle_pdf, Light, TriangleShape};
use crate::material::Material;
use crate::math::{cosine_hemisphere_pdf, power_heuristic, sample_cosine_hemisphere, Frame, Rgb};
use crate::sampler::VertexBatch;
use crate::scene::{IntegratorKind, RenderSettings, Scene};
use crate::spawn::SurfacePoint;
use glam::{Vec2, Vec3};
use std::f32::consts::FRAC_1_PI;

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

/// What the lane kernel reads of a mesh.
struct LaneMesh<'s> {
    mesh: &'s TriangleMesh,
    /// Per-vertex shading normals per time step, if the mesh has them.
    normals: Option<&'s [Vec<Vec3>]>,
    reflectance: Rgb,
    /// Emitted radiance (zero where the mesh does not emit).
    emission: Rgb,
    emits: bool,
    two_sided: bool,
    /// Index of the mesh's first triangle light, for emitters that are lights.
    first_light: Option<u32>,
}

/// A scene as the lane kernel shades it; [`LaneScene::new`] says whether it can.
pub struct LaneScene<'s> {
    scene: &'s Scene,
    meshes: Vec<LaneMesh<'s>>,
}

impl<'s> LaneScene<'s> {
    /// The lane kernel's view of `scene`, or None when the scene uses something the kernel
    /// does not model (then the per-path shading runs): a material other than constant
    /// Lambertian, a normal map, instances (rigid motion).
    pub fn new(scene: &'s Scene) -> Option<LaneScene<'s>> {
        let g = &scene.geometry;
        if !g.instances.is_empty() {
            return None;
        }
        if scene.surface_maps.iter().any(|m| m.normal.is_some()) {
            return None;
        }
        let mut meshes = Vec::with_capacity(g.meshes.len());
        for (mesh, shading) in g.meshes.iter().zip(&scene.shading) {
            let normals = shading.normals.as_deref();
            let reflectance = match &scene.materials[shading.material as usize] {
                m @ Material::Diffuse(_) => match m.constant_bsdf() {
                    Some(Bsdf::Diffuse(d)) => d.reflectance,
                    _ => return None,
                },
                _ => return None,
            };
            meshes.push(LaneMesh {
                mesh,
                normals,
                reflectance,
                emission: shading.emission.unwrap_or(Rgb::ZERO),
                emits: shading.emission.is_some(),
                two_sided: shading.two_sided,
                first_light: shading.light_offset,
            });
        }
        Some(LaneScene { scene, meshes })
    }
}

/// A chunk's inputs, gathered from the paths and the scene.
#[derive(Default)]
struct Gathered {
    /// Lanes in use (the rest are padding).
    n: usize,
    /// The lane's ray hit a surface.
    hit: Lanes<bool>,
    /// The path may go on past this surface (within the depth limit).
    deep: Lanes<bool>,
    /// The ray's direction and (clamped) time.
    d: V3s,
    time: Lanes<f32>,
    b1: Lanes<f32>,
    b2: Lanes<f32>,
    p0: V3s,
    p1: V3s,
    p2: V3s,
    /// The hit triangle's vertex normals, where its mesh has them.
    has_normals: Lanes<bool>,
    n0: V3s,
    n1: V3s,
    n2: V3s,
    beta: V3s,
    reflectance: V3s,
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
    u_light: [Lanes<f32>; 2],
    u_choice: Lanes<f32>,
    u_roulette: Lanes<f32>,
    u_bsdf: [Lanes<f32>; 2],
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
}

/// What shading a chunk decided.
#[derive(Default)]
struct Shaded {
    shadow: Lanes<bool>,
    /// The shadow ray (made by [`crate::spawn`]) and its extent.
    shadow_ray: Rays,
    shadow_t_max: Lanes<f32>,
    contribution: V3s,
    /// The path goes on with the ray `next` and throughput `beta`.
    alive: Lanes<bool>,
    /// The throughput stopped being finite (the sample is discarded).
    fault: Lanes<bool>,
    beta: V3s,
    pdf: Lanes<f32>,
    next: Rays,
}

/// Shades the live paths `live` (their hits `hits`; their vertex numbers from `numbers`
/// when it has them, else drawn per path) of one step in chunks of [`LANES`]: adds
/// emission to the paths, queues the NEE shadow rays in `shadows`, and pushes the paths
/// that go on to `next_live` with their next ray. The same state changes as the
/// per-path steps ([`super::emission`], [`super::next_event`], [`super::scatter`]) make,
/// bit for bit.
#[inline(always)]
pub(super) fn shade_lanes(
    ls: &LaneScene,
    paths: &mut [Lane],
    live: &[u32],
    hits: &[Option<Hit>],
    numbers: Option<&VertexBatch>,
    shadows: &mut Vec<(u32, ShadowQuery)>,
    next_live: &mut Vec<u32>,
) {
    let settings = &ls.scene.settings;
    // Made once per step, not per chunk (zeroing them per chunk measured 2 % of a
    // Cornell render): every chunk writes each field its first `n` lanes read, and
    // nothing reads the lanes past `n`.
    let mut g = Gathered::default();
    let mut sf = Surfaces::default();
    let mut ch = Chosen::default();
    let mut out = Shaded::default();
    for base in (0..live.len()).step_by(LANES) {
        let n = (live.len() - base).min(LANES);
        g.n = n;
        gather(
            ls,
            paths,
            &live[base..base + n],
            &hits[base..base + n],
            &mut g,
        );
        for k in 0..n {
            if g.deep[k] {
                let u = match numbers {
                    Some(batch) => batch.get(base + k),
                    None => {
                        let lane = &mut paths[live[base + k] as usize];
                        lane.sampler.vertex(lane.state.vertex())
                    }
                };
                g.u_light[0][k] = u.light_point.x;
                g.u_light[1][k] = u.light_point.y;
                g.u_choice[k] = u.light_choice;
                g.u_roulette[k] = u.roulette;
                g.u_bsdf[0][k] = u.bsdf_direction.x;
                g.u_bsdf[1][k] = u.bsdf_direction.y;
            }
        }
        reconstruct(settings, &g, &mut sf);
        if settings.integrator != IntegratorKind::Bsdf {
            choose(ls, &g, &sf, &mut ch);
        }
        shade(settings, &g, &sf, &ch, &mut out);
        for k in 0..n {
            let i = live[base + k];
            let state = &mut paths[i as usize].state;
            if !g.hit[k] {
                super::escaped(ls.scene, state);
                continue;
            }
            if sf.emitted_any[k] {
                state.l += sf.emitted.get(k);
            }
            if out.shadow[k] {
                shadows.push((
                    i,
                    ShadowQuery {
                        ray: out.shadow_ray.get(k),
                        t_max: out.shadow_t_max[k],
                        contribution: out.contribution.get(k),
                    },
                ));
            }
            if out.fault[k] {
                state.fault = Some(PathFault::NonFiniteThroughput);
            }
            if out.alive[k] {
                state.beta = out.beta.get(k);
                state.prev_specular = false;
                state.prev_pdf = out.pdf[k];
                state.prev_sp = Some(SurfacePoint {
                    p: sf.p.get(k),
                    p_error: sf.p_error.get(k),
                    n: sf.ng.get(k),
                });
                state.cone_width = 0.0;
                state.segment += 1;
                state.ray = out.next.get(k);
                next_live.push(i);
            }
        }
    }
}

/// Loads a chunk's paths, hits and hit triangles into `g` (scalar: the loads depend on
/// each lane's data).
#[inline(always)]
fn gather(ls: &LaneScene, paths: &[Lane], live: &[u32], hits: &[Option<Hit>], g: &mut Gathered) {
    let max_depth = ls.scene.settings.max_depth;
    let (lights, geometry) = (&ls.scene.lights, &ls.scene.geometry);
    for (k, (&i, hit)) in live.iter().zip(hits).enumerate() {
        let state = &paths[i as usize].state;
        // A ray that escapes ends its path (the environment's light is added on write-back).
        let Some(hit) = hit else {
            g.hit[k] = false;
            g.deep[k] = false;
            continue;
        };
        let mesh = &ls.meshes[hit.mesh as usize];
        let idx = mesh.mesh.indices[hit.prim as usize];
        let time = state.ray.clamped_time();
        g.hit[k] = true;
        g.deep[k] = state.segment < max_depth;
        g.d.set(k, state.ray.d);
        g.time[k] = time;
        g.b1[k] = hit.b1;
        g.b2[k] = hit.b2;
        // At the lane's time, as the scene's hit reconstruction takes them.
        let [p0, p1, p2] = mesh.mesh.triangle_at(hit.prim, time);
        g.p0.set(k, p0);
        g.p1.set(k, p1);
        g.p2.set(k, p2);
        g.has_normals[k] = mesh.normals.is_some();
        if let Some(keys) = mesh.normals {
            let key = mesh.mesh.key_at(time);
            g.n0.set(k, vertex_at(keys, key, idx[0]));
            g.n1.set(k, vertex_at(keys, key, idx[1]));
            g.n2.set(k, vertex_at(keys, key, idx[2]));
        }
        g.beta.set(k, state.beta);
        g.reflectance.set(k, mesh.reflectance);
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
/// ([`crate::scene::Scene::interaction`], [`super::Vertex::new`], [`super::emission`] for
/// this kernel's scenes). No switch and no conditional store in the loop: LLVM
/// vectorises only loops whose branches become selects.
#[inline(always)]
fn reconstruct(settings: &RenderSettings, g: &Gathered, sf: &mut Surfaces) {
    let mode = settings.integrator;
    let (bsdf_only, nee_only) = (mode == IntegratorKind::Bsdf, mode == IntegratorKind::Nee);
    for k in 0..LANES {
        let corners = [g.p0.get(k), g.p1.get(k), g.p2.get(k)];
        let d = g.d.get(k);
        let (p, p_error) = hit_point(corners, g.b1[k], g.b2[k]);
        let ng0 = winding_normal(corners);
        let (b1, b2) = (g.b1[k], g.b2[k]);
        let b0 = 1.0 - b1 - b2;
        let ns0 = (b0 * g.n0.get(k) + b1 * g.n1.get(k) + b2 * g.n2.get(k)).normalize_or_zero();
        let ns0 = if g.has_normals[k] { ns0 } else { Vec3::ZERO };
        let wo = -d.normalize();
        // A sliver too thin for its normal to be computed: face the ray.
        let ng = if ng0 == Vec3::ZERO { wo } else { ng0 };
        // The shading normal on the geometric normal's side (the geometric normal where
        // there is none).
        let ns = if ns0 == Vec3::ZERO || !ns0.is_finite() {
            ng
        } else if ng.dot(ns0) < 0.0 {
            -ns0
        } else {
            ns0
        };
        // Lambertian surfaces are shaded on the side the path arrives from.
        let flip = wo.dot(ng) < 0.0;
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
        let lit = g.hit[k] && g.emits[k] && (g.two_sided[k] || wo.dot(ng) > 0.0);
        let light_pdf = solid_angle_pdf(g.own_pmf[k], g.own_area[k], g.prev_p.get(k), p, ng);
        let mis_w = power_heuristic(1.0, g.prev_pdf[k], 1.0, light_pdf);
        let w = if g.prev_specular[k] || bsdf_only {
            1.0
        } else if nee_only {
            0.0
        } else if g.has_prev[k] {
            mis_w
        } else {
            1.0
        };
        sf.emitted.set(k, g.beta.get(k) * le * w);
        sf.emitted_any[k] = lit && le != Rgb::ZERO;
    }
}

/// Picks each deep lane's light (scalar: the choice reads the light table).
#[inline(always)]
fn choose(ls: &LaneScene, g: &Gathered, sf: &Surfaces, ch: &mut Chosen) {
    let (lights, geometry) = (&ls.scene.lights, &ls.scene.geometry);
    for k in 0..g.n {
        ch.chosen[k] = false;
        ch.infinite[k] = false;
        if !g.deep[k] {
            continue;
        }
        let receiver = SurfacePoint {
            p: sf.p.get(k),
            p_error: sf.p_error.get(k),
            n: sf.ng.get(k),
        };
        let Some((i, pmf)) = lights.choose(&receiver, g.u_choice[k]) else {
            continue;
        };
        let t = match lights.get(i) {
            Some(Light::Triangle(t)) => t,
            Some(Light::Environment(e)) => {
                // Sampled here, per lane: a map's sampling searches its distribution.
                let u = Vec2::new(g.u_light[0][k], g.u_light[1][k]);
                let s = e.sample(pmf, u);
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

/// Next-event estimation, BSDF sampling and roulette across lanes ([`super::next_event`]
/// and [`super::scatter`] with [`crate::bsdf::Diffuse`]). Every lane computes every
/// value and the masks say which count, so the loop has no branch LLVM cannot turn
/// into a select.
#[inline(always)]
fn shade(settings: &RenderSettings, g: &Gathered, sf: &Surfaces, ch: &Chosen, out: &mut Shaded) {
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
        let f = g.reflectance.get(k) * FRAC_1_PI;
        let beta = g.beta.get(k);
        // Next-event estimation.
        let shape = TriangleShape {
            corners: [ch.c0.get(k), ch.c1.get(k), ch.c2.get(k)],
            n: ch.n.get(k),
            area: ch.area[k],
        };
        let u_light = Vec2::new(g.u_light[0][k], g.u_light[1][k]);
        let sample = shape.sample_from(sp.p, u_light, ch.pmf[k], ch.two_sided[k]);
        let infinite = ch.infinite[k];
        let sampled_light = sample.is_some() || infinite;
        let (lp, wi, pdf) = sample.unwrap_or((nowhere, Vec3::ZERO, 0.0));
        let (wi, pdf) = if infinite {
            (ch.wi.get(k), ch.pdf[k])
        } else {
            (wi, pdf)
        };
        let wi_local = frame.to_local(wi);
        // Two-sided: a `wo` below the shading surface (a shading normal tilted away from
        // the viewer) is shaded with both directions mirrored, as the BSDFs' `upper` does.
        let flip = wo_local.z < 0.0;
        let (wo_z, wi_z) = if flip {
            (-wo_local.z, -wi_local.z)
        } else {
            (wo_local.z, wi_local.z)
        };
        let lit = wo_z > 0.0 && wi_z > 0.0;
        let valid = wi.dot(ng_side) * wo_ng > 0.0;
        // The shadow ray: to the light's point, or towards the environment.
        let time = g.time[k];
        let (shadow_ray, t_max) = sp.spawn_shadow_ray(&lp, wi, infinite, time);
        let w = if mis {
            power_heuristic(1.0, pdf, 1.0, cosine_hemisphere_pdf(wi_z))
        } else {
            1.0
        };
        out.shadow[k] = g.deep[k]
            && ch.chosen[k]
            && sampled_light
            && pdf > 0.0
            && pdf.is_finite()
            && lit
            && f != Rgb::ZERO
            && valid;
        out.shadow_ray.set(k, &shadow_ray);
        out.shadow_t_max[k] = t_max;
        out.contribution
            .set(k, beta * f * ch.le.get(k) * (wi_local.z.abs() * w / pdf));
        // BSDF sampling: the cosine-weighted hemisphere.
        // (in the mirrored frame where `wo` is below, as `upper` does).
        let wi_up = sample_cosine_hemisphere(Vec2::new(g.u_bsdf[0][k], g.u_bsdf[1][k]));
        let pdf = cosine_hemisphere_pdf(wi_up.z);
        let wi_local = if flip {
            Vec3::new(wi_up.x, wi_up.y, -wi_up.z)
        } else {
            wi_up
        };
        let wi = frame.from_local(wi_local);
        let sampled = pdf > 0.0 && wo_z > 0.0 && wi.dot(ng_side) * wo_ng > 0.0;
        let next = beta * (f * (wi_local.z.abs() / pdf));
        let finite = next.is_finite();
        // Roulette, on the segment count the path goes on with.
        let q = roulette.survival(g.segment[k] + 1, next);
        let survives = q >= 1.0 || g.u_roulette[k] < q;
        out.fault[k] = g.deep[k] && sampled && !finite;
        out.alive[k] = g.deep[k] && sampled && finite && next != Rgb::ZERO && survives;
        out.beta.set(k, if q < 1.0 { next / q } else { next });
        out.pdf[k] = pdf;
        out.next.set(k, &sp.spawn_ray(wi, time));
    }
}
