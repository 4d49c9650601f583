//! The shim for Rust callers: the C API called exactly as SIM_JSON calls it, for the built-in
//! simulator's SITL side (`demo`, `sim --json --publish`, `bench`) and the tests. Every call goes
//! through the `extern "C"` functions, so what is tested here is what ArduPilot links.

use std::ffi::{CStr, CString};

use wire::{AlarmEvent, Frame, Residual};

use crate::*;

/// How long a lockstep simulator's wait polls for its residual before it sleeps, us: enough for
/// an answer from a service that catches the frame spinning, short against a frame period.
/// cbindgen:ignore
pub const LOCKSTEP_SPIN_US: u64 = 50;

/// Why the shim refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{call} failed ({code}): {message}")]
pub struct ShimError {
    /// The C function.
    pub call: &'static str,
    /// Its `SITL_SHIM_*` code.
    pub code: i32,
    /// `sitl_shim_last_error()`.
    pub message: String,
}

/// An open shim of one SITL instance.
pub struct ShimLink {
    shim: *mut SitlShim,
    /// The shim's count of frames no service received, at the latest publish.
    unobserved: u64,
}

fn check(call: &'static str, code: i32) -> Result<i32, ShimError> {
    if code >= 0 {
        return Ok(code);
    }
    // SAFETY: sitl_shim_last_error never returns null, and its text stays valid until the next
    // failing call on this thread, after this copy
    let message = unsafe { CStr::from_ptr(sitl_shim_last_error()) }
        .to_string_lossy()
        .into_owned();
    Err(ShimError {
        call,
        code,
        message,
    })
}

impl ShimLink {
    /// Opens the shim for `instance` of the setup `prefix` (None: the default one); with
    /// `residuals` it also reads residuals back, and a wait first polls for `spin_us`.
    pub fn open(
        instance: u32,
        prefix: Option<&str>,
        residuals: bool,
        spin_us: u64,
    ) -> Result<ShimLink, ShimError> {
        let prefix = prefix.map(|p| CString::new(p).unwrap_or_default());
        let options = SitlShimOptions {
            instance,
            wait_for_residuals: u32::from(residuals),
            timeout_us: 2_000_000,
            prefix: prefix.as_ref().map_or(std::ptr::null(), |p| p.as_ptr()),
            spin_us,
            ..SitlShimOptions::new()
        };
        let mut shim = std::ptr::null_mut();
        // SAFETY: both pointers are to locals; the prefix is a NUL-terminated string that
        // outlives the call
        check("sitl_shim_open", unsafe {
            sitl_shim_open(&options, &mut shim)
        })?;
        Ok(ShimLink {
            shim,
            unobserved: 0,
        })
    }

    /// Publishes a frame; whether a service received it.
    pub fn publish(&mut self, frame: &Frame) -> Result<bool, ShimError> {
        // SAFETY: `self.shim` is the open shim this link owns; `frame` is a valid reference
        check("sitl_shim_publish", unsafe {
            sitl_shim_publish(self.shim, frame)
        })?;
        let unobserved = self.stats()?.unobserved;
        let received = unobserved == self.unobserved;
        self.unobserved = unobserved;
        Ok(received)
    }

    /// The answer to the latest publish (whose count is `frame_count`), waiting at most
    /// `timeout_us`; None on a timeout.
    pub fn wait(
        &mut self,
        frame_count: u32,
        timeout_us: u64,
    ) -> Result<Option<Residual>, ShimError> {
        let mut out = Residual::pending(0, 0, 0);
        // SAFETY: the open shim this link owns, and a local to write into
        let code = check("sitl_shim_wait_residual", unsafe {
            sitl_shim_wait_residual(self.shim, frame_count, timeout_us, &mut out)
        })?;
        Ok((code == SITL_SHIM_OK).then_some(out))
    }

    /// The oldest alarm event not yet taken, if any.
    pub fn poll_alarm(&mut self) -> Result<Option<AlarmEvent>, ShimError> {
        let mut out = AlarmEvent::default();
        // SAFETY: the open shim this link owns, and a local to write into
        let code = check("sitl_shim_poll_alarm", unsafe {
            sitl_shim_poll_alarm(self.shim, &mut out)
        })?;
        Ok((code == SITL_SHIM_OK).then_some(out))
    }

    /// The shim's counters.
    pub fn stats(&self) -> Result<SitlShimStats, ShimError> {
        let mut stats = SitlShimStats::default();
        // SAFETY: the open shim this link owns, and a local of the size its `size` field says
        check("sitl_shim_stats", unsafe {
            sitl_shim_stats(self.shim, &mut stats)
        })?;
        Ok(stats)
    }
}

impl Drop for ShimLink {
    fn drop(&mut self) {
        // SAFETY: the open shim this link owns, never used again
        unsafe { sitl_shim_close(self.shim) };
    }
}
