//! The Embree device: creation, the error callback and the memory monitor, and
//! [`EmbreeError`].

use crate::accel::PacketWidth;
use embree_sys as sys;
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
    pub(super) fn ember(code: &str, message: impl Into<String>) -> Self {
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
pub(super) struct DeviceInner {
    pub(super) raw: sys::RTCDevice,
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
    pub(super) inner: Arc<DeviceInner>,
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

    /// `requested`, with `Auto` replaced by the widest packet this CPU and Embree build
    /// trace natively (16 with AVX-512, 8 with AVX2), or single rays if neither.
    pub fn resolve_packets(&self, requested: PacketWidth) -> PacketWidth {
        if requested != PacketWidth::Auto {
            return requested;
        }
        let native = |p| {
            // SAFETY: the device is valid; the property is read-only.
            unsafe { sys::rtcGetDeviceProperty(self.inner.raw, p) != 0 }
        };
        if native(sys::RTCDeviceProperty::RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED) {
            PacketWidth::Sixteen
        } else if native(sys::RTCDeviceProperty::RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED) {
            PacketWidth::Eight
        } else {
            PacketWidth::Single
        }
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
    pub(super) fn check(&self, what: &str) -> Result<(), EmbreeError> {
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
