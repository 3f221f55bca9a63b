//! The safe Embree layer: the only module of the workspace that uses `unsafe`.
//!
//! RAII wrappers own every Embree handle from the moment it is created ([`Device`],
//! the scene under construction, geometries, and the committed [`EmbreeAccel`]), so no
//! error path leaks. An error callback that never panics records Embree's messages; every
//! build step returns a `Result` with Embree's code and message. Queries do no per-ray
//! error checks: queries on valid rays cannot fail, and invalid rays (NaN/Inf origin or
//! direction) are rejected before they reach Embree, whose Debian build has no
//! invalid-ray filtering.
//!
//! The Embree 3 / 4 differences (`rtcIntersect1` with an intersect context vs with
//! intersect arguments, the header directory and library name) are selected by
//! `cfg(embree3)` / `cfg(embree4)`, set by `build.rs` from `embree-sys`'s metadata.
//!
//! The floating-point environment (FTZ/DAZ, which Embree recommends for speed) is left
//! alone on purpose: changing MXCSR from Rust is undefined behaviour, and Embree is correct
//! without it.
#![allow(unsafe_code)]

mod build;
mod device;
mod filter;

pub use device::{Device, EmbreeError};

use super::{Accel, BuildOptions, PacketWidth, RayBatch, RayBlock, SceneGeometry, RAY_BLOCK};
use crate::geometry::{Hit, Ray};
use build::{instance_geometry, triangle_geometry, RawScene};
use embree_sys as sys;
use embree_sys::inline::RTC_INVALID_GEOMETRY_ID;

/// A committed Embree scene built from a [`SceneGeometry`]; answers queries from any
/// number of threads at once.
pub struct EmbreeAccel {
    top: RawScene,
    /// One scene per prototype (None: no triangles), kept alive (the instances also
    /// retain them).
    _prototypes: Vec<Option<RawScene>>,
    /// Per prototype: geometry id in its scene → mesh index.
    prototype_meshes: Vec<Vec<u32>>,
    /// Per instance: its prototype (its geometry id in the top scene is
    /// `instance_base` + its index).
    instance_prototype: Vec<u32>,
    /// Geometry ids of instances start here (after all top-level meshes).
    instance_base: u32,
    /// The packet width batched queries use (never `Auto`: resolved at build).
    packets: PacketWidth,
    /// The alpha masks the filter callbacks read (their geometries' user data), kept alive.
    _alpha: Vec<std::sync::Arc<crate::alpha::AlphaMask>>,
    /// Whether any geometry has an alpha filter (else rays carry no seed).
    has_alpha: bool,
    device: Device,
}

// SAFETY: a committed scene is thread-safe for rtcIntersect1/rtcOccluded1 ("multiple
// threads can trace rays into a committed scene", rtcCommitScene(3)); it is never modified
// after commit.
unsafe impl Send for EmbreeAccel {}
// SAFETY: as above.
unsafe impl Sync for EmbreeAccel {}

impl EmbreeAccel {
    /// Builds the scene: world-space meshes keep their index as geometry id; each
    /// prototype gets one scene of its meshes (geometry id: position in the prototype),
    /// shared by all its instances, which get top-level geometry ids after the meshes.
    pub fn build(
        device: &Device,
        geometry: &SceneGeometry,
        opts: &BuildOptions,
    ) -> Result<EmbreeAccel, EmbreeError> {
        let top = RawScene::new(device, opts)?;
        let instanced = geometry.instanced_mask();
        for (id, mesh) in geometry.meshes.iter().enumerate() {
            // A mesh without triangles has nothing to hit (and Embree would see a
            // one-element buffer of garbage): leave it out.
            if !instanced[id] && !mesh.indices.is_empty() {
                let g = triangle_geometry(device, mesh, id as u32)?;
                top.attach(device, g, id as u32)?;
            }
        }
        let mut prototypes = Vec::with_capacity(geometry.prototypes.len());
        for (p, proto) in geometry.prototypes.iter().enumerate() {
            let mut scene = None;
            for (local, &m) in proto.meshes.iter().enumerate() {
                let mesh = geometry.meshes.get(m as usize).ok_or_else(|| {
                    EmbreeError::ember(
                        "EMBER_INVALID_INSTANCE",
                        format!("prototype {p} names mesh {m} of {}", geometry.meshes.len()),
                    )
                })?;
                if mesh.indices.is_empty() {
                    continue;
                }
                let s = match &mut scene {
                    Some(s) => s,
                    None => scene.insert(RawScene::new(device, opts)?),
                };
                let g = triangle_geometry(device, mesh, m)?;
                s.attach(device, g, local as u32)?;
            }
            if let Some(s) = &scene {
                s.commit(device)?;
            }
            prototypes.push(scene);
        }
        let instance_base = geometry.meshes.len() as u32;
        for (i, inst) in geometry.instances.iter().enumerate() {
            let scene = prototypes.get(inst.prototype as usize).ok_or_else(|| {
                EmbreeError::ember(
                    "EMBER_INVALID_INSTANCE",
                    format!(
                        "instance {i} names prototype {} of {}",
                        inst.prototype,
                        geometry.prototypes.len()
                    ),
                )
            })?;
            if let Some(scene) = scene {
                let ig = instance_geometry(device, inst, scene)?;
                top.attach(device, ig, instance_base + i as u32)?;
            }
        }
        top.commit(device)?;
        let alpha: Vec<_> = geometry
            .meshes
            .iter()
            .filter_map(|m| m.alpha.clone())
            .collect();
        Ok(EmbreeAccel {
            top,
            _prototypes: prototypes,
            prototype_meshes: geometry
                .prototypes
                .iter()
                .map(|p| p.meshes.clone())
                .collect(),
            instance_prototype: geometry.instances.iter().map(|i| i.prototype).collect(),
            instance_base,
            packets: device.resolve_packets(opts.packets),
            has_alpha: !alpha.is_empty(),
            _alpha: alpha,
            device: device.clone(),
        })
    }

    /// The packet width batched queries use (resolved from [`BuildOptions::packets`]).
    pub fn packet_width(&self) -> PacketWidth {
        self.packets
    }

    /// Embree's version number (e.g. 31305).
    pub fn embree_version(&self) -> u32 {
        self.device.version()
    }

    /// The ray's alpha seed, carried in its `id` (read by the alpha filters).
    #[inline]
    fn seed(&self, ray: &Ray) -> u32 {
        if self.has_alpha {
            crate::alpha::ray_seed(ray.o, ray.d, ray.clamped_time())
        } else {
            0
        }
    }

    fn ray(ray: &Ray, t_max: f32, seed: u32) -> sys::RTCRay {
        sys::RTCRay {
            org_x: ray.o.x,
            org_y: ray.o.y,
            org_z: ray.o.z,
            tnear: 0.0,
            dir_x: ray.d.x,
            dir_y: ray.d.y,
            dir_z: ray.d.z,
            time: ray.clamped_time(),
            tfar: t_max,
            mask: u32::MAX,
            id: seed,
            flags: 0,
        }
    }

    /// The backend-neutral hit from Embree's hit fields (None when nothing was hit).
    #[inline(always)]
    fn hit(&self, t: f32, geom: u32, inst: u32, prim: u32, u: f32, v: f32) -> Option<Hit> {
        if geom == RTC_INVALID_GEOMETRY_ID {
            return None;
        }
        let (mesh, instance) = if inst == RTC_INVALID_GEOMETRY_ID {
            (geom, None)
        } else {
            let i = inst - self.instance_base;
            let p = self.instance_prototype[i as usize];
            (self.prototype_meshes[p as usize][geom as usize], Some(i))
        };
        Some(Hit {
            t,
            mesh,
            prim,
            b1: u,
            b2: v,
            instance,
        })
    }

    #[inline(always)]
    fn accepts(ray: &Ray, t_max: f32) -> bool {
        // `!(t_max > 0)` also rejects a NaN t_max.
        ray.is_valid() & (t_max > 0.0)
    }
}

impl Accel for EmbreeAccel {
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        if !Self::accepts(ray, t_max) {
            return None;
        }
        let mut rh = sys::RTCRayHit {
            ray: Self::ray(ray, t_max, self.seed(ray)),
            hit: sys::RTCHit {
                geomID: RTC_INVALID_GEOMETRY_ID,
                ..Default::default()
            },
        };
        rh.hit.instID.fill(RTC_INVALID_GEOMETRY_ID);
        #[cfg(embree3)]
        {
            let mut ctx = sys::inline::rtcInitIntersectContext();
            // SAFETY: committed scene; `ctx` and `rh` are valid, aligned, live for the call.
            unsafe { sys::rtcIntersect1(self.top.raw, &mut ctx, &mut rh) };
        }
        #[cfg(embree4)]
        {
            let mut ctx = sys::inline::rtcInitRayQueryContext();
            let mut args = sys::inline::rtcInitIntersectArguments();
            args.context = &mut ctx;
            // SAFETY: committed scene; `args`, `ctx` and `rh` are valid and live for the call.
            unsafe { sys::rtcIntersect1(self.top.raw, &mut rh, &mut args) };
        }
        self.hit(
            rh.ray.tfar,
            rh.hit.geomID,
            rh.hit.instID[0],
            rh.hit.primID,
            rh.hit.u,
            rh.hit.v,
        )
    }

    fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        if !Self::accepts(ray, t_max) {
            return false;
        }
        let mut r = Self::ray(ray, t_max, self.seed(ray));
        #[cfg(embree3)]
        {
            let mut ctx = sys::inline::rtcInitIntersectContext();
            // SAFETY: committed scene; `ctx` and `r` are valid, aligned, live for the call.
            unsafe { sys::rtcOccluded1(self.top.raw, &mut ctx, &mut r) };
        }
        #[cfg(embree4)]
        {
            let mut ctx = sys::inline::rtcInitRayQueryContext();
            let mut args = sys::inline::rtcInitOccludedArguments();
            args.context = &mut ctx;
            // SAFETY: committed scene; `args`, `ctx` and `r` are valid and live for the call.
            unsafe { sys::rtcOccluded1(self.top.raw, &mut r, &mut args) };
        }
        // Embree sets tfar to -inf on a hit.
        r.tfar < 0.0
    }

    // Both batch queries run in the widest instruction set the CPU has (below).
    fn intersect_batch(&self, rays: &RayBatch, out: &mut [Option<Hit>]) {
        intersect_batch_in_widest_isa(self, rays, out)
    }

    fn occluded_batch(&self, rays: &RayBatch, out: &mut [bool]) {
        occluded_batch_in_widest_isa(self, rays, out)
    }
}

// The batch queries, compiled for the instruction sets of the wavefront kernels that call
// them (`per_kernel_isa!`), the widest the CPU has chosen at run time: the kernels reach
// them through `dyn Accel`, so they are not inlined into the kernels' wider code, and
// filling a packet and reading its hits are loops over lanes that LLVM vectorises (in
// baseline code they took 0.8 % more of a Cornell render's instructions). Even a kernel
// forced to baseline code calls these: the copies they make are exact in any set.
per_kernel_isa! {
    fn intersect_batch_in_widest_isa(a: &EmbreeAccel, rays: &RayBatch, out: &mut [Option<Hit>]) {
        match a.packets {
            PacketWidth::Sixteen => a.intersect16(rays, out),
            PacketWidth::Eight => a.intersect8(rays, out),
            PacketWidth::Single | PacketWidth::Auto => {
                for (o, (ray, t_max)) in out.iter_mut().zip(rays.iter()) {
                    *o = a.intersect(&ray, t_max);
                }
            }
        }
    }

    /// As [`intersect_batch_in_widest_isa`], for occlusion.
    fn occluded_batch_in_widest_isa(a: &EmbreeAccel, rays: &RayBatch, out: &mut [bool]) {
        match a.packets {
            PacketWidth::Sixteen => a.occluded16(rays, out),
            PacketWidth::Eight => a.occluded8(rays, out),
            PacketWidth::Single | PacketWidth::Auto => {
                for (o, (ray, t_max)) in out.iter_mut().zip(rays.iter()) {
                    *o = a.occluded(&ray, t_max);
                }
            }
        }
    }
}

/// Packet queries of one width: `rtcIntersectN` / `rtcOccludedN` over chunks of `N`
/// rays, with the lane mask Embree needs. Generated for 8 and 16 lanes, whose packet
/// structs differ only in their array lengths.
macro_rules! packet_queries {
    ($n:literal, $mask:ident, $ray_n:ident, $rayhit_n:ident, $isect:ident, $occl:ident,
     $isect_fn:ident, $occl_fn:ident, $fill:ident) => {
        /// A packet's lane mask (-1: trace the lane, 0: leave it): Embree requires it
        /// aligned like the packet (rtcIntersect8(3), rtcIntersect16(3)).
        #[repr(C, align(64))]
        struct $mask([i32; $n]);

        impl EmbreeAccel {
            #[inline(always)]
            fn $isect_fn(&self, rays: &RayBatch, out: &mut [Option<Hit>]) {
                for (c, out) in out[..rays.len()].chunks_mut($n).enumerate() {
                    // SAFETY: the packet struct is plain old data (floats and integers):
                    // all zeros is a valid value; every lane Embree reads is filled below or
                    // masked off.
                    let mut rh: sys::$rayhit_n = unsafe { std::mem::zeroed() };
                    let valid = self.$fill(&mut rh.ray, rays, c * $n, out.len());
                    rh.hit.geomID.fill(RTC_INVALID_GEOMETRY_ID);
                    for level in rh.hit.instID.iter_mut() {
                        level.fill(RTC_INVALID_GEOMETRY_ID);
                    }
                    #[cfg(embree3)]
                    {
                        let mut ctx = sys::inline::rtcInitIntersectContext();
                        // SAFETY: committed scene; `valid`, `ctx` and `rh` are valid, aligned
                        // (the mask's and the bindings' alignment) and live for the call.
                        unsafe { sys::$isect(valid.0.as_ptr(), self.top.raw, &mut ctx, &mut rh) };
                    }
                    #[cfg(embree4)]
                    {
                        let mut ctx = sys::inline::rtcInitRayQueryContext();
                        let mut args = sys::inline::rtcInitIntersectArguments();
                        args.context = &mut ctx;
                        // SAFETY: committed scene; `valid`, `args`, `ctx` and `rh` are valid,
                        // aligned and live for the call.
                        unsafe { sys::$isect(valid.0.as_ptr(), self.top.raw, &mut rh, &mut args) };
                    }
                    for (i, o) in out.iter_mut().enumerate() {
                        *o = self.hit(
                            rh.ray.tfar[i],
                            rh.hit.geomID[i],
                            rh.hit.instID[0][i],
                            rh.hit.primID[i],
                            rh.hit.u[i],
                            rh.hit.v[i],
                        );
                    }
                }
            }

            #[inline(always)]
            fn $occl_fn(&self, rays: &RayBatch, out: &mut [bool]) {
                for (c, out) in out[..rays.len()].chunks_mut($n).enumerate() {
                    // SAFETY: as in the intersection query above.
                    let mut r: sys::$ray_n = unsafe { std::mem::zeroed() };
                    let valid = self.$fill(&mut r, rays, c * $n, out.len());
                    #[cfg(embree3)]
                    {
                        let mut ctx = sys::inline::rtcInitIntersectContext();
                        // SAFETY: as in the intersection query above.
                        unsafe { sys::$occl(valid.0.as_ptr(), self.top.raw, &mut ctx, &mut r) };
                    }
                    #[cfg(embree4)]
                    {
                        let mut ctx = sys::inline::rtcInitRayQueryContext();
                        let mut args = sys::inline::rtcInitOccludedArguments();
                        args.context = &mut ctx;
                        // SAFETY: as in the intersection query above.
                        unsafe { sys::$occl(valid.0.as_ptr(), self.top.raw, &mut r, &mut args) };
                    }
                    for (i, o) in out.iter_mut().enumerate() {
                        // Masked-off lanes keep their tfar, which may be negative: they are
                        // not occluded, as `occluded` says of rays it does not trace.
                        *o = (valid.0[i] != 0) & (r.tfar[i] < 0.0);
                    }
                }
            }

            /// Writes the `n` rays from `first` of `rays` (`first` a multiple of the
            /// packet width, `n` at most a packet's worth) into a packet, each lane as
            /// [`EmbreeAccel::ray`] makes it, with its alpha seed as its `id`; returns the
            /// mask of the lanes Embree may trace: those whose ray
            /// [`EmbreeAccel::accepts`]. The batch's blocks are the packet's lanes, so this
            /// is one loop over lanes with selects, which LLVM vectorises.
            #[inline(always)]
            fn $fill(&self, p: &mut sys::$ray_n, rays: &RayBatch, first: usize, n: usize) -> $mask {
                let mut valid = $mask([0; $n]);
                for h in 0..$n / RAY_BLOCK {
                    // Lanes past the batch's end are unused ones, which `accepts` refuses.
                    let b = rays.blocks().get(first / RAY_BLOCK + h);
                    let b = b.unwrap_or(&RayBlock::UNUSED);
                    for k in 0..RAY_BLOCK {
                        let i = h * RAY_BLOCK + k;
                        let ray = Ray::new(
                            glam::Vec3::new(b.o[0][k], b.o[1][k], b.o[2][k]),
                            glam::Vec3::new(b.d[0][k], b.d[1][k], b.d[2][k]),
                            b.time[k],
                        );
                        let ok = EmbreeAccel::accepts(&ray, b.t_max[k]);
                        // Masked-off lanes still hold a well-formed ray: Debian's Embree
                        // 3.13.5 asserts that packet rays are valid
                        // (`bvh_intersector_hybrid.cpp:141`) on AVX2, and a NaN lane
                        // aborted the process.
                        let pick = |v: f32, placeholder: f32| if ok { v } else { placeholder };
                        p.org_x[i] = pick(ray.o.x, 0.0);
                        p.org_y[i] = pick(ray.o.y, 0.0);
                        p.org_z[i] = pick(ray.o.z, 0.0);
                        p.tnear[i] = 0.0;
                        p.dir_x[i] = pick(ray.d.x, 0.0);
                        p.dir_y[i] = pick(ray.d.y, 0.0);
                        p.dir_z[i] = pick(ray.d.z, 1.0);
                        p.time[i] = pick(ray.clamped_time(), 0.0);
                        p.tfar[i] = pick(b.t_max[k], 0.0);
                        p.mask[i] = u32::MAX;
                        p.id[i] = 0;
                        p.flags[i] = 0;
                        valid.0[i] = if ok { -1 } else { 0 };
                    }
                }
                if self.has_alpha {
                    for i in 0..n {
                        if valid.0[i] != 0 {
                            p.id[i] = self.seed(&rays.get(first + i).0);
                        }
                    }
                }
                valid
            }
        }
    };
}

packet_queries!(
    16,
    ValidMask16,
    RTCRay16,
    RTCRayHit16,
    rtcIntersect16,
    rtcOccluded16,
    intersect16,
    occluded16,
    fill_packet16
);
packet_queries!(
    8,
    ValidMask8,
    RTCRay8,
    RTCRayHit8,
    rtcIntersect8,
    rtcOccluded8,
    intersect8,
    occluded8,
    fill_packet8
);
