//! Rust ports of the header-only `RTC_FORCEINLINE` initialisers, mirroring the installed
//! headers line by line. Optional members (`instStackSize`, `minWidthDistanceFactor`,
//! `instPrimID`) exist or not according to `rtcore_config.h`; they start from the
//! zeroed `Default` of the generated struct, which is what the C initialisers set too.

use crate::*;

/// `RTC_INVALID_GEOMETRY_ID`, `((unsigned int)-1)` in `rtcore_common.h`: a cast macro that
/// bindgen cannot evaluate.
pub const RTC_INVALID_GEOMETRY_ID: u32 = u32::MAX;

/// Port of `rtcInitIntersectContext` (Embree 3, `rtcore_common.h`).
#[cfg(embree3)]
pub fn rtcInitIntersectContext() -> RTCIntersectContext {
    let mut context = RTCIntersectContext {
        flags: RTCIntersectContextFlags::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT,
        filter: None,
        ..Default::default()
    };
    context.instID.fill(RTC_INVALID_GEOMETRY_ID);
    context
}

/// Port of `rtcInitRayQueryContext` (Embree 4, `rtcore_common.h`).
#[cfg(embree4)]
pub fn rtcInitRayQueryContext() -> RTCRayQueryContext {
    let mut context = RTCRayQueryContext::default();
    context.instID.fill(RTC_INVALID_GEOMETRY_ID);
    #[cfg(embree_instance_array)]
    context.instPrimID.fill(RTC_INVALID_GEOMETRY_ID);
    context
}

/// Port of `rtcInitIntersectArguments` (Embree 4, `rtcore_scene.h`). `context` stays null:
/// the caller points it at its own [`rtcInitRayQueryContext`].
#[cfg(embree4)]
pub fn rtcInitIntersectArguments() -> RTCIntersectArguments {
    RTCIntersectArguments {
        flags: RTCRayQueryFlags::RTC_RAY_QUERY_FLAG_INCOHERENT,
        feature_mask: RTCFeatureFlags::RTC_FEATURE_FLAG_ALL,
        context: std::ptr::null_mut(),
        filter: None,
        intersect: None,
        ..Default::default()
    }
}

/// Port of `rtcInitOccludedArguments` (Embree 4, `rtcore_scene.h`).
#[cfg(embree4)]
pub fn rtcInitOccludedArguments() -> RTCOccludedArguments {
    RTCOccludedArguments {
        flags: RTCRayQueryFlags::RTC_RAY_QUERY_FLAG_INCOHERENT,
        feature_mask: RTCFeatureFlags::RTC_FEATURE_FLAG_ALL,
        context: std::ptr::null_mut(),
        filter: None,
        occluded: None,
        ..Default::default()
    }
}

/// Port of `rtcInitQuaternionDecomposition` (`rtcore_quaternion.h`, same in 3 and 4): the
/// identity (unit scale, no skew or shift, unit quaternion, zero translation).
pub fn rtcInitQuaternionDecomposition() -> RTCQuaternionDecomposition {
    RTCQuaternionDecomposition {
        scale_x: 1.0,
        scale_y: 1.0,
        scale_z: 1.0,
        skew_xy: 0.0,
        skew_xz: 0.0,
        skew_yz: 0.0,
        shift_x: 0.0,
        shift_y: 0.0,
        shift_z: 0.0,
        quaternion_r: 1.0,
        quaternion_i: 0.0,
        quaternion_j: 0.0,
        quaternion_k: 0.0,
        translation_x: 0.0,
        translation_y: 0.0,
        translation_z: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    // The ABI guard, against what gcc 12 reports for the installed headers on x86_64
    // (Embree 3.13.5 and 4.3.3, one instance level): RTCRay 48 bytes; RTCHit 32 bytes in
    // Embree 3, 48 in Embree 4 (instPrimID and padding); RTCRayHit 80 / 96 bytes; all
    // aligned to 16, the hit at offset 48.
    #[test]
    fn ray_hit_layout_matches_c() {
        assert_eq!(size_of::<RTCRay>(), 48);
        assert_eq!(align_of::<RTCRay>(), 16);
        #[cfg(embree3)]
        assert_eq!((size_of::<RTCHit>(), size_of::<RTCRayHit>()), (32, 80));
        #[cfg(embree4)]
        assert_eq!((size_of::<RTCHit>(), size_of::<RTCRayHit>()), (48, 96));
        assert_eq!(align_of::<RTCRayHit>(), 16);
        assert_eq!(offset_of!(RTCRayHit, hit), 48);
        assert_eq!(offset_of!(RTCRay, tfar), 32);
        assert_eq!(offset_of!(RTCHit, primID), 20);
        assert_eq!(offset_of!(RTCHit, geomID), 24);
        assert_eq!(offset_of!(RTCHit, instID), 28);
    }

    #[cfg(embree3)]
    #[test]
    fn intersect_context_port() {
        // gcc: flags (4) + pad + filter pointer (8) + instID[1] (4) + pad = 24 bytes, align 8.
        assert_eq!(size_of::<RTCIntersectContext>(), 24);
        assert_eq!(align_of::<RTCIntersectContext>(), 8);
        let c = rtcInitIntersectContext();
        assert_eq!(
            c.flags,
            RTCIntersectContextFlags::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT
        );
        assert!(c.filter.is_none());
        assert!(c.instID.iter().all(|&id| id == RTC_INVALID_GEOMETRY_ID));
    }

    #[cfg(embree4)]
    #[test]
    fn ray_query_arguments_port() {
        // gcc: RTCRayQueryContext 8 bytes (instID, instPrimID); the arguments 32, align 8.
        assert_eq!(size_of::<RTCRayQueryContext>(), 8);
        assert_eq!(size_of::<RTCIntersectArguments>(), 32);
        assert_eq!(size_of::<RTCOccludedArguments>(), 32);
        assert_eq!(offset_of!(RTCIntersectArguments, context), 8);
        let c = rtcInitRayQueryContext();
        assert!(c.instID.iter().all(|&id| id == RTC_INVALID_GEOMETRY_ID));
        let a = rtcInitIntersectArguments();
        assert_eq!(a.flags, RTCRayQueryFlags::RTC_RAY_QUERY_FLAG_INCOHERENT);
        assert_eq!(a.feature_mask, RTCFeatureFlags::RTC_FEATURE_FLAG_ALL);
        assert!(a.context.is_null() && a.filter.is_none() && a.intersect.is_none());
        let o = rtcInitOccludedArguments();
        assert!(o.context.is_null() && o.occluded.is_none());
    }

    #[test]
    fn quaternion_decomposition_is_identity() {
        assert_eq!(size_of::<RTCQuaternionDecomposition>(), 64);
        let q = rtcInitQuaternionDecomposition();
        assert_eq!(
            (q.scale_x, q.scale_y, q.scale_z, q.quaternion_r),
            (1.0, 1.0, 1.0, 1.0)
        );
        assert_eq!(
            (q.quaternion_i, q.translation_x, q.skew_xy),
            (0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn version_matches_library() {
        // SAFETY: a fresh device from a null config; released before returning.
        unsafe {
            let device = rtcNewDevice(std::ptr::null());
            assert!(!device.is_null());
            let v = rtcGetDeviceProperty(device, RTCDeviceProperty::RTC_DEVICE_PROPERTY_VERSION);
            rtcReleaseDevice(device);
            assert_eq!(v as u32 / 10000, EMBREE_MAJOR);
        }
    }
}
