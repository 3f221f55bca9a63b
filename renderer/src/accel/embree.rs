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

use super::{Accel, BuildOptions, BuildQuality, SceneGeometry};
use crate::geometry::{Hit, Ray, TriangleMesh};
use crate::motion::{Instance, Trs};
use embree_sys as sys;
use embree_sys::inline::RTC_INVALID_GEOMETRY_ID;
use std::ffi::{c_char, c_void, CStr, CString};
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex};

/// An error reported by Embree (or by this layer before calling it).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("Embree error {code}: {message}")]
pub struct EmbreeError {
    /// Embree's error code name (`RTC_ERROR_INVALID_ARGUMENT`, ...), or `EMBER_*` for
    /// errors this layer detects itself.
    pub code: String,
    /// Embree's message.
    pub message: String,
}

impl EmbreeError {
    fn ember(code: &str, message: impl Into<String>) -> Self {
        EmbreeError {
            code: code.into(),
            message: message.into(),
        }
    }
}

fn code_name(code: sys::RTCError) -> String {
    format!("{code:?}")
}

/// What the error callback writes into; shared by the device and everything created from
/// it, so the callback's user pointer stays valid for as long as Embree can call it.
struct DeviceInner {
    raw: sys::RTCDevice,
    last_error: Mutex<Option<(sys::RTCError, String)>>,
    /// Bytes Embree has allocated (geometry buffers, BVHs), as its memory monitor reports.
    bytes: AtomicI64,
    /// The most `bytes` has been.
    peak_bytes: AtomicI64,
}

// SAFETY: Embree devices are thread-safe ("all API calls are thread-safe unless stated
// otherwise", rtcNewDevice(3)); the error slot is behind a Mutex.
unsafe impl Send for DeviceInner {}
// SAFETY: as above.
unsafe impl Sync for DeviceInner {}

impl Drop for DeviceInner {
    fn drop(&mut self) {
        // SAFETY: `raw` is a valid device we own one reference to; every object created from
        // it holds an Arc to this struct, so nothing uses the callback's pointer afterwards.
        unsafe { sys::rtcReleaseDevice(self.raw) }
    }
}

/// Records Embree's errors. Must never panic (it is called from C): a poisoned lock is
/// recovered, and a message that is not UTF-8 is converted lossily.
extern "C" fn error_callback(user: *mut c_void, code: sys::RTCError, message: *const c_char) {
    if user.is_null() {
        return;
    }
    // SAFETY: `user` is the `DeviceInner` registered in `Device::new`, alive while the
    // device is (see `DeviceInner`).
    let inner = unsafe { &*(user as *const DeviceInner) };
    let text = if message.is_null() {
        String::new()
    } else {
        // SAFETY: Embree passes a NUL-terminated string valid for the call.
        unsafe { CStr::from_ptr(message) }
            .to_string_lossy()
            .into_owned()
    };
    let mut slot = match inner.last_error.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    };
    *slot = Some((code, text));
}

/// Counts Embree's allocations (positive `bytes`) and frees (negative). Never refuses an
/// allocation and never panics (it is called from C, from Embree's build threads: relaxed
/// atomics suffice for a statistic).
extern "C" fn memory_callback(user: *mut c_void, bytes: isize, _post: bool) -> bool {
    if !user.is_null() {
        // SAFETY: `user` is the `DeviceInner` registered in `Device::new`, alive while the
        // device is (see `DeviceInner`).
        let inner = unsafe { &*(user as *const DeviceInner) };
        let now = inner.bytes.fetch_add(bytes as i64, Ordering::Relaxed) + bytes as i64;
        inner.peak_bytes.fetch_max(now, Ordering::Relaxed);
    }
    true
}

/// An Embree device. Cheap to clone (reference counted).
#[derive(Clone)]
pub struct Device {
    inner: Arc<DeviceInner>,
}

impl Device {
    /// Creates a device with Embree's configuration string (e.g. `"threads=2"`; empty for
    /// defaults).
    pub fn new(config: &str) -> Result<Device, EmbreeError> {
        let config = CString::new(config)
            .map_err(|_| EmbreeError::ember("EMBER_INVALID_CONFIG", "config contains NUL"))?;
        // SAFETY: `config` is a valid C string for the duration of the call.
        let raw = unsafe { sys::rtcNewDevice(config.as_ptr()) };
        if raw.is_null() {
            // SAFETY: querying the thread's device-creation error with a null device is the
            // documented way (rtcGetDeviceError(3)).
            let code = unsafe { sys::rtcGetDeviceError(std::ptr::null_mut()) };
            return Err(EmbreeError {
                code: code_name(code),
                message: "rtcNewDevice failed".into(),
            });
        }
        let inner = Arc::new(DeviceInner {
            raw,
            last_error: Mutex::new(None),
            bytes: AtomicI64::new(0),
            peak_bytes: AtomicI64::new(0),
        });
        // SAFETY: the callbacks never panic, and the pointer they receive is the Arc's
        // contents, kept alive by every object that can trigger the callback.
        unsafe {
            sys::rtcSetDeviceErrorFunction(
                raw,
                Some(error_callback),
                Arc::as_ptr(&inner) as *mut c_void,
            );
            sys::rtcSetDeviceMemoryMonitorFunction(
                raw,
                Some(memory_callback),
                Arc::as_ptr(&inner) as *mut c_void,
            );
        }
        Ok(Device { inner })
    }

    /// Bytes Embree holds now (geometry buffers and acceleration structures of every scene
    /// of this device), from its memory monitor.
    pub fn allocated_bytes(&self) -> u64 {
        self.inner.bytes.load(Ordering::Relaxed).max(0) as u64
    }

    /// The most bytes Embree has held at once (build-time temporaries included).
    pub fn peak_allocated_bytes(&self) -> u64 {
        self.inner.peak_bytes.load(Ordering::Relaxed).max(0) as u64
    }

    /// Embree's version number, e.g. 31305 for 3.13.5 or 40303 for 4.3.3.
    pub fn version(&self) -> u32 {
        // SAFETY: the device is valid; the property is read-only.
        let v = unsafe {
            sys::rtcGetDeviceProperty(
                self.inner.raw,
                sys::RTCDeviceProperty::RTC_DEVICE_PROPERTY_VERSION,
            )
        };
        v as u32
    }

    /// Turns the device's pending error, if any, into an `Err`, naming `what` failed.
    fn check(&self, what: &str) -> Result<(), EmbreeError> {
        // SAFETY: the device is valid; this reads and clears the per-thread error code.
        let code = unsafe { sys::rtcGetDeviceError(self.inner.raw) };
        let recorded = {
            let mut slot = match self.inner.last_error.lock() {
                Ok(g) => g,
                Err(p) => p.into_inner(),
            };
            slot.take()
        };
        match (code, recorded) {
            (sys::RTCError::RTC_ERROR_NONE, None) => Ok(()),
            (sys::RTCError::RTC_ERROR_NONE, Some((c, m))) => Err(EmbreeError {
                code: code_name(c),
                message: format!("{what}: {m}"),
            }),
            (c, m) => Err(EmbreeError {
                code: code_name(c),
                message: format!("{what}: {}", m.map(|(_, m)| m).unwrap_or_default()),
            }),
        }
    }
}

/// An owned scene handle (uncommitted or committed).
struct RawScene {
    raw: sys::RTCScene,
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
struct RawGeometry {
    raw: sys::RTCGeometry,
}

impl Drop for RawGeometry {
    fn drop(&mut self) {
        // SAFETY: we own one reference to the valid geometry.
        unsafe { sys::rtcReleaseGeometry(self.raw) }
    }
}

impl RawScene {
    fn new(device: &Device, opts: &BuildOptions) -> Result<RawScene, EmbreeError> {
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

    fn attach(&self, device: &Device, geom: RawGeometry, id: u32) -> Result<(), EmbreeError> {
        // SAFETY: valid geometry (committed) and scene; `geom` is released on drop after the
        // scene took its own reference.
        unsafe {
            sys::rtcCommitGeometry(geom.raw);
            sys::rtcAttachGeometryByID(self.raw, geom.raw, id);
        }
        device.check("attaching geometry")
    }

    fn commit(&self, device: &Device) -> Result<(), EmbreeError> {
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

fn triangle_geometry(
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

fn instance_geometry(
    device: &Device,
    inst: &Instance,
    child: &RawScene,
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
    // SAFETY: valid geometry and committed child scene (the instance retains it).
    unsafe { sys::rtcSetGeometryInstancedScene(geom.raw, child.raw) };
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

/// A committed Embree scene built from a [`SceneGeometry`]; answers queries from any
/// number of threads at once.
pub struct EmbreeAccel {
    top: RawScene,
    /// Child scenes of instances, kept alive (the instances also retain them).
    _children: Vec<RawScene>,
    /// Instance geometry id (in the top scene) → mesh index.
    instance_mesh: Vec<u32>,
    /// Geometry ids of instances start here (after all top-level meshes).
    instance_base: u32,
    device: Device,
}

// SAFETY: a committed scene is thread-safe for rtcIntersect1/rtcOccluded1 ("multiple
// threads can trace rays into a committed scene", rtcCommitScene(3)); it is never modified
// after commit.
unsafe impl Send for EmbreeAccel {}
// SAFETY: as above.
unsafe impl Sync for EmbreeAccel {}

impl EmbreeAccel {
    /// Builds the scene: world-space meshes keep their index as geometry id; each instance
    /// gets a child scene with its mesh (id 0) and a top-level geometry id after the meshes.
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
        let instance_base = geometry.meshes.len() as u32;
        let mut children = Vec::new();
        let mut instance_mesh = Vec::new();
        for (i, inst) in geometry.instances.iter().enumerate() {
            let mesh = geometry.meshes.get(inst.mesh as usize).ok_or_else(|| {
                EmbreeError::ember(
                    "EMBER_INVALID_INSTANCE",
                    format!(
                        "instance {i} names mesh {} of {}",
                        inst.mesh,
                        geometry.meshes.len()
                    ),
                )
            })?;
            instance_mesh.push(inst.mesh);
            if mesh.indices.is_empty() {
                continue;
            }
            let child = RawScene::new(device, opts)?;
            let g = triangle_geometry(device, mesh, inst.mesh)?;
            child.attach(device, g, 0)?;
            child.commit(device)?;
            let ig = instance_geometry(device, inst, &child)?;
            top.attach(device, ig, instance_base + i as u32)?;
            children.push(child);
        }
        top.commit(device)?;
        Ok(EmbreeAccel {
            top,
            _children: children,
            instance_mesh,
            instance_base,
            device: device.clone(),
        })
    }

    /// Embree's version number (e.g. 31305).
    pub fn embree_version(&self) -> u32 {
        self.device.version()
    }

    fn ray(ray: &Ray, t_max: f32) -> sys::RTCRay {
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
            id: 0,
            flags: 0,
        }
    }

    /// The backend-neutral hit from Embree's hit fields (None when nothing was hit).
    fn hit(&self, t: f32, geom: u32, inst: u32, prim: u32, u: f32, v: f32) -> Option<Hit> {
        if geom == RTC_INVALID_GEOMETRY_ID {
            return None;
        }
        let (mesh, instance) = if inst == RTC_INVALID_GEOMETRY_ID {
            (geom, None)
        } else {
            let i = inst - self.instance_base;
            (self.instance_mesh[i as usize], Some(i))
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

    fn accepts(ray: &Ray, t_max: f32) -> bool {
        // `!(t_max > 0)` also rejects a NaN t_max.
        ray.is_valid() && t_max > 0.0
    }
}

impl Accel for EmbreeAccel {
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        if !Self::accepts(ray, t_max) {
            return None;
        }
        let mut rh = sys::RTCRayHit {
            ray: Self::ray(ray, t_max),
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
        let mut r = Self::ray(ray, t_max);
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

    fn intersect_batch(&self, rays: &[(Ray, f32)], out: &mut [Option<Hit>]) {
        for (rays, out) in rays.chunks(PACKET).zip(out.chunks_mut(PACKET)) {
            // SAFETY: RTCRayHit16 is plain old data (floats and integers): all zeros is a
            // valid value; every lane Embree reads is filled below or masked off.
            let mut rh: sys::RTCRayHit16 = unsafe { std::mem::zeroed() };
            let valid = fill_packet(&mut rh.ray, rays);
            rh.hit.geomID.fill(RTC_INVALID_GEOMETRY_ID);
            for level in rh.hit.instID.iter_mut() {
                level.fill(RTC_INVALID_GEOMETRY_ID);
            }
            #[cfg(embree3)]
            {
                let mut ctx = sys::inline::rtcInitIntersectContext();
                // SAFETY: committed scene; `valid`, `ctx` and `rh` are valid, 64-byte aligned
                // (ValidMask's and the bindings' alignment) and live for the call.
                unsafe { sys::rtcIntersect16(valid.0.as_ptr(), self.top.raw, &mut ctx, &mut rh) };
            }
            #[cfg(embree4)]
            {
                let mut ctx = sys::inline::rtcInitRayQueryContext();
                let mut args = sys::inline::rtcInitIntersectArguments();
                args.context = &mut ctx;
                // SAFETY: committed scene; `valid`, `args`, `ctx` and `rh` are valid,
                // aligned and live for the call.
                unsafe { sys::rtcIntersect16(valid.0.as_ptr(), self.top.raw, &mut rh, &mut args) };
            }
            for (i, o) in out.iter_mut().enumerate().take(rays.len()) {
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

    fn occluded_batch(&self, rays: &[(Ray, f32)], out: &mut [bool]) {
        for (rays, out) in rays.chunks(PACKET).zip(out.chunks_mut(PACKET)) {
            // SAFETY: as in `intersect_batch`.
            let mut r: sys::RTCRay16 = unsafe { std::mem::zeroed() };
            let valid = fill_packet(&mut r, rays);
            #[cfg(embree3)]
            {
                let mut ctx = sys::inline::rtcInitIntersectContext();
                // SAFETY: as in `intersect_batch`.
                unsafe { sys::rtcOccluded16(valid.0.as_ptr(), self.top.raw, &mut ctx, &mut r) };
            }
            #[cfg(embree4)]
            {
                let mut ctx = sys::inline::rtcInitRayQueryContext();
                let mut args = sys::inline::rtcInitOccludedArguments();
                args.context = &mut ctx;
                // SAFETY: as in `intersect_batch`.
                unsafe { sys::rtcOccluded16(valid.0.as_ptr(), self.top.raw, &mut r, &mut args) };
            }
            for (i, o) in out.iter_mut().enumerate().take(rays.len()) {
                // Masked-off lanes keep their tfar, which may be negative: they are not
                // occluded, as `occluded` says of rays it does not trace.
                *o = valid.0[i] != 0 && r.tfar[i] < 0.0;
            }
        }
    }
}

/// Rays per Embree packet query (`rtcIntersect16`: AVX-512 width; Embree splits it on
/// narrower ISAs).
const PACKET: usize = 16;

/// A packet's lane mask (-1: trace the lane, 0: leave it): Embree requires it aligned
/// like the packet (rtcIntersect16(3)).
#[repr(C, align(64))]
struct ValidMask([i32; PACKET]);

/// Writes `rays` (at most [`PACKET`]) into the first lanes of a packet; returns the mask
/// of the lanes Embree may trace: those whose ray [`EmbreeAccel::accepts`].
fn fill_packet(p: &mut sys::RTCRay16, rays: &[(Ray, f32)]) -> ValidMask {
    let mut valid = ValidMask([0; PACKET]);
    for (i, (ray, t_max)) in rays.iter().enumerate() {
        fill_lane(p, i, ray, *t_max);
        valid.0[i] = if EmbreeAccel::accepts(ray, *t_max) {
            -1
        } else {
            0
        };
    }
    valid
}

/// Writes one ray into lane `i` of a packet.
fn fill_lane(p: &mut sys::RTCRay16, i: usize, ray: &Ray, t_max: f32) {
    p.org_x[i] = ray.o.x;
    p.org_y[i] = ray.o.y;
    p.org_z[i] = ray.o.z;
    p.tnear[i] = 0.0;
    p.dir_x[i] = ray.d.x;
    p.dir_y[i] = ray.d.y;
    p.dir_z[i] = ray.d.z;
    p.time[i] = ray.clamped_time();
    p.tfar[i] = t_max;
    p.mask[i] = u32::MAX;
    p.id[i] = i as u32;
    p.flags[i] = 0;
}
