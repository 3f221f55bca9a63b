//! Alpha cut-outs in Embree: intersection and occlusion filter callbacks, registered only
//! on the geometries of meshes that have an [`AlphaMask`] (opaque geometry has no callback
//! and pays nothing).
//!
//! The callback reads the ray's alpha seed ([`crate::alpha::ray_seed`] of the world ray)
//! from the ray's `id` field, where the queries put it: Embree hands the filter the ray in
//! the instance's object space, and the seed must not depend on that. The mask is the
//! geometry's user pointer; [`super::EmbreeAccel`] keeps every mask alive as long as the
//! scene.
//!
//! Both Embree 3 and 4 call geometry filters on every candidate hit, for single rays and
//! packets (`RTCFilterFunctionNArguments` has the same fields in both; Embree 4 calls
//! them when the query's feature mask has `RTC_FEATURE_FLAG_FILTER_FUNCTION_IN_GEOMETRY`,
//! which `rtcInitIntersectArguments` / `rtcInitOccludedArguments` set with
//! `RTC_FEATURE_FLAG_ALL`). Rejecting a hit is writing 0 to its valid lane.

use super::build::RawGeometry;
use super::device::{Device, EmbreeError};
use crate::alpha::AlphaMask;
use embree_sys as sys;
use std::ffi::c_void;
use std::sync::Arc;

/// Offsets, in 4-byte words per lane, of the fields read from `RTCRayN` and `RTCHitN`
/// (structure-of-arrays with `N` lanes per field, in declaration order, the same in
/// Embree 3 and 4): ray `id` is the 11th field; hit `u`, `v`, `primID` the 4th to 6th.
const RAY_ID: usize = 10;
const HIT_U: usize = 3;
const HIT_V: usize = 4;
const HIT_PRIM: usize = 5;

/// The filter for both queries: rejects the hits the mask cuts away.
unsafe extern "C" fn alpha_filter(args: *const sys::RTCFilterFunctionNArguments) {
    // SAFETY: Embree passes valid arguments for the duration of the call: `valid` has `N`
    // lanes, `ray` and `hit` are N-wide SOA packets, and the user pointer is the
    // `AlphaMask` registered in `attach_alpha`, kept alive by the accelerator.
    unsafe {
        let a = &*args;
        let mask = &*(a.geometryUserPtr as *const AlphaMask);
        let n = a.N as usize;
        let ray = a.ray as *const u32;
        let hit = a.hit as *const u32;
        for i in 0..n {
            let valid = a.valid.add(i);
            if *valid == 0 {
                continue;
            }
            let seed = *ray.add(RAY_ID * n + i);
            let u = f32::from_bits(*hit.add(HIT_U * n + i));
            let v = f32::from_bits(*hit.add(HIT_V * n + i));
            let prim = *hit.add(HIT_PRIM * n + i);
            if !mask.keeps(prim, u, v, seed) {
                *valid = 0;
            }
        }
    }
}

/// Registers the alpha filters on `geom` (before it is committed), with `mask` as user
/// data; the caller keeps `mask` alive while the geometry exists.
pub(super) fn attach_alpha(
    device: &Device,
    geom: &RawGeometry,
    mask: &Arc<AlphaMask>,
) -> Result<(), EmbreeError> {
    // SAFETY: valid device; the property is read-only.
    let supported = unsafe {
        sys::rtcGetDeviceProperty(
            device.inner.raw,
            sys::RTCDeviceProperty::RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED,
        )
    };
    if supported == 0 {
        return Err(EmbreeError::ember(
            "EMBER_NO_FILTER_FUNCTIONS",
            "this Embree was built without filter functions, which alpha cut-outs need (use --accel bvh)",
        ));
    }
    // SAFETY: valid, uncommitted geometry; the user pointer outlives it (see above) and is
    // only read, from any thread, by `alpha_filter`.
    unsafe {
        sys::rtcSetGeometryUserData(geom.raw, Arc::as_ptr(mask) as *mut c_void);
        sys::rtcSetGeometryIntersectFilterFunction(geom.raw, Some(alpha_filter));
        sys::rtcSetGeometryOccludedFilterFunction(geom.raw, Some(alpha_filter));
    }
    device.check("setting alpha filters")
}
