//! Building Embree scenes: owned scene and geometry handles, triangle meshes with time
//! steps, and instances (of a prototype's scene, shared by all its instances) with
//! (quaternion) motion.

use super::device::{Device, DeviceInner, EmbreeError};
use crate::accel::{BuildOptions, BuildQuality};
use crate::geometry::TriangleMesh;
use crate::motion::{Instance, Trs};
use embree_sys as sys;
use std::ffi::c_void;
use std::sync::Arc;

/// An owned scene handle (uncommitted or committed).
pub(super) struct RawScene {
    pub(super) raw: sys::RTCScene,
    _device: Arc<DeviceInner>,
}

impl Drop for RawScene {
    fn drop(&mut self) {
        // SAFETY: we own one reference to the valid scene.
        unsafe { sys::rtcReleaseScene(self.raw) }
    }
}

/// An owned geometry handle; dropped (released) once attached, since the scene keeps its
/// own reference (rtcAttachGeometry(3)).
pub(super) struct RawGeometry {
    pub(super) raw: sys::RTCGeometry,
}

impl Drop for RawGeometry {
    fn drop(&mut self) {
        // SAFETY: we own one reference to the valid geometry.
        unsafe { sys::rtcReleaseGeometry(self.raw) }
    }
}

impl RawScene {
    pub(super) fn new(device: &Device, opts: &BuildOptions) -> Result<RawScene, EmbreeError> {
        // SAFETY: valid device.
        let raw = unsafe { sys::rtcNewScene(device.inner.raw) };
        if raw.is_null() {
            device.check("rtcNewScene")?;
            return Err(EmbreeError::ember(
                "EMBER_NULL",
                "rtcNewScene returned null",
            ));
        }
        let scene = RawScene {
            raw,
            _device: device.inner.clone(),
        };
        let mut flags = sys::RTCSceneFlags::RTC_SCENE_FLAG_NONE;
        if opts.robust {
            flags |= sys::RTCSceneFlags::RTC_SCENE_FLAG_ROBUST;
        }
        if opts.compact {
            flags |= sys::RTCSceneFlags::RTC_SCENE_FLAG_COMPACT;
        }
        let quality = match opts.quality {
            BuildQuality::Low => sys::RTCBuildQuality::RTC_BUILD_QUALITY_LOW,
            BuildQuality::Medium => sys::RTCBuildQuality::RTC_BUILD_QUALITY_MEDIUM,
            BuildQuality::High => sys::RTCBuildQuality::RTC_BUILD_QUALITY_HIGH,
        };
        // SAFETY: valid, uncommitted scene.
        unsafe {
            sys::rtcSetSceneFlags(raw, flags);
            sys::rtcSetSceneBuildQuality(raw, quality);
        }
        device.check("configuring scene")?;
        Ok(scene)
    }

    pub(super) fn attach(
        &self,
        device: &Device,
        geom: RawGeometry,
        id: u32,
    ) -> Result<(), EmbreeError> {
        // SAFETY: valid geometry (committed) and scene; `geom` is released on drop after the
        // scene took its own reference.
        unsafe {
            sys::rtcCommitGeometry(geom.raw);
            sys::rtcAttachGeometryByID(self.raw, geom.raw, id);
        }
        device.check("attaching geometry")
    }

    pub(super) fn commit(&self, device: &Device) -> Result<(), EmbreeError> {
        // SAFETY: valid scene, not used by other threads during the build.
        unsafe { sys::rtcCommitScene(self.raw) };
        device.check("rtcCommitScene")
    }
}

fn new_geometry(device: &Device, kind: sys::RTCGeometryType) -> Result<RawGeometry, EmbreeError> {
    // SAFETY: valid device.
    let raw = unsafe { sys::rtcNewGeometry(device.inner.raw, kind) };
    if raw.is_null() {
        device.check("rtcNewGeometry")?;
        return Err(EmbreeError::ember(
            "EMBER_NULL",
            "rtcNewGeometry returned null",
        ));
    }
    Ok(RawGeometry { raw })
}

/// Validates a mesh before it reaches Embree, whose behaviour on bad indices is undefined.
fn validate_mesh(mesh: &TriangleMesh, id: u32) -> Result<(), EmbreeError> {
    let n = mesh.keys.first().map_or(0, Vec::len);
    if mesh.keys.is_empty() || mesh.keys.iter().any(|k| k.len() != n) {
        return Err(EmbreeError::ember(
            "EMBER_INVALID_MESH",
            format!("mesh {id}: time steps must all have the same vertex count"),
        ));
    }
    if mesh.keys.len() > sys::RTC_MAX_TIME_STEP_COUNT as usize {
        return Err(EmbreeError::ember(
            "EMBER_INVALID_MESH",
            format!(
                "mesh {id}: {} time steps, Embree allows at most {}",
                mesh.keys.len(),
                sys::RTC_MAX_TIME_STEP_COUNT
            ),
        ));
    }
    if let Some(bad) = mesh.indices.iter().flatten().find(|&&i| i as usize >= n) {
        return Err(EmbreeError::ember(
            "EMBER_INVALID_MESH",
            format!("mesh {id}: vertex index {bad} out of range ({n} vertices)"),
        ));
    }
    Ok(())
}

pub(super) fn triangle_geometry(
    device: &Device,
    mesh: &TriangleMesh,
    id: u32,
) -> Result<RawGeometry, EmbreeError> {
    validate_mesh(mesh, id)?;
    let geom = new_geometry(device, sys::RTCGeometryType::RTC_GEOMETRY_TYPE_TRIANGLE)?;
    // Embree honours a geometry's time range only when it has time steps: a static mesh
    // that exists for part of the shutter gets two equal steps.
    let partial = mesh.time_range != (0.0, 1.0);
    let keys: Vec<&Vec<glam::Vec3>> = if partial && mesh.keys.len() == 1 {
        vec![&mesh.keys[0], &mesh.keys[0]]
    } else {
        mesh.keys.iter().collect()
    };
    let steps = keys.len() as u32;
    if steps > 1 {
        // SAFETY: valid geometry; `steps` ≤ RTC_MAX_TIME_STEP_COUNT checked above.
        unsafe { sys::rtcSetGeometryTimeStepCount(geom.raw, steps) };
    }
    if partial {
        // SAFETY: valid geometry.
        unsafe { sys::rtcSetGeometryTimeRange(geom.raw, mesh.time_range.0, mesh.time_range.1) };
    }
    for (slot, key) in keys.iter().enumerate() {
        // Embree owns, aligns and pads the buffer (rtcSetNewGeometryBuffer(3)).
        // SAFETY: valid geometry; the returned pointer (if non-null) has room for
        // `key.len()` items of 12 bytes, which is exactly what we write.
        unsafe {
            let ptr = sys::rtcSetNewGeometryBuffer(
                geom.raw,
                sys::RTCBufferType::RTC_BUFFER_TYPE_VERTEX,
                slot as u32,
                sys::RTCFormat::RTC_FORMAT_FLOAT3,
                12,
                key.len().max(1),
            ) as *mut [f32; 3];
            if ptr.is_null() {
                device.check("allocating vertex buffer")?;
                return Err(EmbreeError::ember("EMBER_NULL", "vertex buffer is null"));
            }
            let dst = std::slice::from_raw_parts_mut(ptr, key.len());
            for (d, p) in dst.iter_mut().zip(key.iter()) {
                *d = p.to_array();
            }
        }
    }
    // SAFETY: as for the vertex buffer, with `indices.len()` items of 12 bytes.
    unsafe {
        let ptr = sys::rtcSetNewGeometryBuffer(
            geom.raw,
            sys::RTCBufferType::RTC_BUFFER_TYPE_INDEX,
            0,
            sys::RTCFormat::RTC_FORMAT_UINT3,
            12,
            mesh.indices.len().max(1),
        ) as *mut [u32; 3];
        if ptr.is_null() {
            device.check("allocating index buffer")?;
            return Err(EmbreeError::ember("EMBER_NULL", "index buffer is null"));
        }
        std::slice::from_raw_parts_mut(ptr, mesh.indices.len()).copy_from_slice(&mesh.indices);
    }
    if let Some(mask) = &mesh.alpha {
        super::filter::attach_alpha(device, &geom, mask)?;
    }
    device.check("building triangle geometry")?;
    Ok(geom)
}

/// The Embree quaternion decomposition of a TRS key (rtcInitQuaternionDecomposition(3)).
fn decomposition(key: &Trs) -> sys::RTCQuaternionDecomposition {
    let mut qd = sys::inline::rtcInitQuaternionDecomposition();
    qd.scale_x = key.scale.x;
    qd.scale_y = key.scale.y;
    qd.scale_z = key.scale.z;
    let q = key.rotation.normalize();
    qd.quaternion_r = q.w;
    qd.quaternion_i = q.x;
    qd.quaternion_j = q.y;
    qd.quaternion_k = q.z;
    qd.translation_x = key.translation.x;
    qd.translation_y = key.translation.y;
    qd.translation_z = key.translation.z;
    qd
}

pub(super) fn instance_geometry(
    device: &Device,
    inst: &Instance,
    prototype: &RawScene,
) -> Result<RawGeometry, EmbreeError> {
    if inst.keys.is_empty() || inst.keys.len() > sys::RTC_MAX_TIME_STEP_COUNT as usize {
        return Err(EmbreeError::ember(
            "EMBER_INVALID_INSTANCE",
            format!(
                "an instance needs 1 to {} transforms",
                sys::RTC_MAX_TIME_STEP_COUNT
            ),
        ));
    }
    let geom = new_geometry(device, sys::RTCGeometryType::RTC_GEOMETRY_TYPE_INSTANCE)?;
    // SAFETY: valid geometry and committed prototype scene (the instance retains it; any
    // number of instances may share it).
    unsafe { sys::rtcSetGeometryInstancedScene(geom.raw, prototype.raw) };
    if inst.keys.len() == 1 {
        let m = inst.keys[0].matrix();
        let cols = [
            m.matrix3.x_axis,
            m.matrix3.y_axis,
            m.matrix3.z_axis,
            m.translation,
        ];
        let xfm: Vec<f32> = cols.iter().flat_map(|c| c.to_array()).collect();
        // SAFETY: 12 floats, column-major 3x4, as RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR requires.
        unsafe {
            sys::rtcSetGeometryTransform(
                geom.raw,
                0,
                sys::RTCFormat::RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR,
                xfm.as_ptr() as *const c_void,
            )
        };
    } else {
        // SAFETY: valid geometry; count checked above.
        unsafe { sys::rtcSetGeometryTimeStepCount(geom.raw, inst.keys.len() as u32) };
        for (step, key) in inst.keys.iter().enumerate() {
            let qd = decomposition(key);
            // SAFETY: valid geometry, step < count, `qd` lives across the call (copied).
            unsafe { sys::rtcSetGeometryTransformQuaternion(geom.raw, step as u32, &qd) };
        }
    }
    device.check("building instance")?;
    Ok(geom)
}
