//! The C ABI that ArduPilot's SIM_JSON backend calls once per physics frame.
//!
//! `sitl_shim_open` connects to the services of one SITL instance; `sitl_shim_publish` sends a
//! frame zero-copy; `sitl_shim_poll_residual` and `sitl_shim_wait_residual` read the observer's
//! answer back, and `sitl_shim_poll_alarm` each raise and clear of its alarms. Every call checks its pointers, returns a `SITL_SHIM_*` code, never unwinds into
//! C or C++, and never blocks longer than its timeout. The observer service may be absent, die or
//! restart at any time: iceoryx2 connects publishers and subscribers as they come and go, frames
//! published while no service listens are counted, and nothing is queued without bound (each
//! subscriber keeps a fixed buffer that overwrites its oldest sample).
//!
//! The error text of the last failed call on a thread is kept by `sitl_shim_last_error`, as
//! `dlerror` does.
//!
//! [`link`] is the same API for Rust callers (the built-in simulator's SITL side, the tests).

pub mod link;

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{LogLevel, ipc, set_log_level};
use wire::departure::LastOut;
use wire::rendezvous::{Rendezvous, Sleeper};
use wire::services::ServiceNames;
use wire::{
    AlarmEvent, Alarms, Frame, FrameStamp, Frames, Residual, Residuals, Transport, TransportError,
};

/// The call succeeded.
pub const SITL_SHIM_OK: i32 = 0;
/// No residual is available yet (not an error).
pub const SITL_SHIM_NO_DATA: i32 = 1;
/// The residual did not arrive within the timeout (not an error).
pub const SITL_SHIM_TIMEOUT: i32 = 2;
/// `sitl_shim_poll_residual` copied a residual, but it answers an earlier publish than the latest
/// (not an error: its `sequence` says which).
pub const SITL_SHIM_STALE: i32 = 3;
/// A required pointer was null.
pub const SITL_SHIM_ERR_NULL: i32 = -1;
/// An argument is out of range (a prefix iceoryx2 cannot use, a channel count above 32, a
/// struct `size` this library cannot read, a `frame_count` that is not the latest publish's).
pub const SITL_SHIM_ERR_INVALID: i32 = -2;
/// The shared-memory transport failed; see `sitl_shim_last_error`.
pub const SITL_SHIM_ERR_TRANSPORT: i32 = -3;
/// The peer was built from another version of the wire types.
pub const SITL_SHIM_ERR_INCOMPATIBLE: i32 = -4;
/// An internal error was caught before it could cross into C.
pub const SITL_SHIM_ERR_INTERNAL: i32 = -5;

/// Options of `sitl_shim_open`. Start from `sitl_shim_options_init()` (the header's), which sets
/// `size`: the library reads only the first `size` bytes and takes the rest as zero, so a caller
/// built against an older header, whose options end earlier, works with a newer library.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct SitlShimOptions {
    /// `sizeof(SitlShimOptions)` as the caller's header has it.
    pub size: u32,
    /// SITL instance (`-I N`): selects the services `sitl/N/...`.
    pub instance: u32,
    /// Non-zero: the shim also subscribes to the residuals and alarm events, for
    /// `sitl_shim_poll_residual`, `sitl_shim_wait_residual` and `sitl_shim_poll_alarm`; zero: it
    /// only publishes frames (those three calls then return `SITL_SHIM_ERR_INVALID`).
    pub wait_for_residuals: u32,
    /// Zero.
    pub reserved: u32,
    /// Upper bound for any blocking inside `sitl_shim_open` (opening a service another process is
    /// creating), and the default of `sitl_shim_wait_residual`, us.
    pub timeout_us: u64,
    /// iceoryx2 prefix of the setup to join, NUL-terminated; null for the default setup.
    pub prefix: *const c_char,
    /// `sitl_shim_wait_residual` first polls for the residual this long, us, before it sleeps on
    /// the residual's event: a fast answer then costs no kernel wake-up (10 to 50 us), at the
    /// price of the waiting thread's CPU for at most this long. While the service runs on this
    /// thread's CPU (or its CPU is not known) the poll yields the core at every turn, so that the
    /// service answers at once; on another CPU it spins without yielding. 0: sleep at once.
    /// While the service itself busy-polls for frames (`serve --wait spin`) the wait polls until
    /// the answer or its timeout, whatever this says: the hard real-time mode, in which neither
    /// side waits for a kernel wake-up.
    pub spin_us: u64,
}

impl SitlShimOptions {
    /// The first layout that carried its size: everything up to `prefix`.
    const FIRST_SIZE: usize = std::mem::offset_of!(SitlShimOptions, spin_us);

    /// Options with `size` set and everything else zero or null, as the header's
    /// `sitl_shim_options_init()` makes them.
    pub fn new() -> Self {
        SitlShimOptions {
            size: std::mem::size_of::<SitlShimOptions>() as u32,
            instance: 0,
            wait_for_residuals: 0,
            reserved: 0,
            timeout_us: 0,
            prefix: std::ptr::null(),
            spin_us: 0,
        }
    }
}

impl Default for SitlShimOptions {
    fn default() -> Self {
        Self::new()
    }
}

/// Counters of a shim, for the host's diagnostics. Set `size` (the header's
/// `sitl_shim_stats_init()` does) before `sitl_shim_stats`: the library fills only that many bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SitlShimStats {
    /// `sizeof(SitlShimStats)` as the caller's header has it.
    pub size: u32,
    /// Zero.
    pub reserved: u32,
    /// Frames published.
    pub published: u64,
    /// Frames published while no subscriber (no observer service) was connected.
    pub unobserved: u64,
    /// Residuals received that answer this shim's publishes.
    pub residuals: u64,
    /// `sitl_shim_wait_residual` calls that timed out.
    pub timeouts: u64,
    /// Residuals received that answer another link's publishes (a previous SITL run, another
    /// publisher on the instance): never returned.
    pub foreign: u64,
}

impl SitlShimStats {
    /// The first layout that carried its size: everything up to `timeouts`.
    const FIRST_SIZE: usize = std::mem::offset_of!(SitlShimStats, foreign);
}

impl Default for SitlShimStats {
    fn default() -> Self {
        SitlShimStats {
            size: std::mem::size_of::<SitlShimStats>() as u32,
            reserved: 0,
            published: 0,
            unobserved: 0,
            residuals: 0,
            timeouts: 0,
            foreign: 0,
        }
    }
}

/// An open shim: the ports of one SITL instance. Opaque to C.
pub struct SitlShim {
    _transport: Transport,
    frames: Publisher<ipc::Service, Frame, FrameStamp>,
    frames_ready: Notifier<ipc::Service>,
    /// Who sleeps: the service is woken only when it may be asleep, and this shim is counted
    /// while it sleeps for an answer.
    rendezvous: Rendezvous,
    /// The residual subscriber and its wake-up, when opened with `wait_for_residuals`.
    answers: Option<Answers>,
    /// This shim's link identity, stamped into every frame and echoed by every answer.
    link: u64,
    /// The sequence and `frame_count` of the latest publish (sequence 0: none yet).
    published: (u64, u32),
    /// Whether a subscriber (a service) received the latest publish.
    observed: bool,
    /// The newest answer to one of this link's publishes.
    latest: Option<Residual>,
    /// The publish times of the latest publishes, by sequence, to time their answers.
    sent: SendTimes,
    /// The round trip to report with the next publish (0: no answer taken since the last).
    round_trip_ns: u64,
    timeout: Duration,
    spin: Duration,
    stats: SitlShimStats,
    /// Declared last, so dropped after every port: the last process of the setup to close
    /// leaves no file behind.
    _last_out: LastOut,
}

/// How many publishes back an answer is still timed: a SITL that polls takes the answer to a
/// publish after its next publish, rarely later.
const TIMED_PUBLISHES: usize = 16;

/// The publish times of the latest [`TIMED_PUBLISHES`] publishes, by sequence.
#[derive(Default)]
struct SendTimes([(u64, u64); TIMED_PUBLISHES]);

impl SendTimes {
    fn sent(&mut self, stamp: &FrameStamp) {
        self.0[stamp.sequence as usize % TIMED_PUBLISHES] = (stamp.sequence, stamp.published_ns);
    }

    /// When publish `sequence` was sent, if it is still kept.
    fn of(&self, sequence: u64) -> Option<u64> {
        let (kept, ns) = self.0[sequence as usize % TIMED_PUBLISHES];
        (kept == sequence && sequence > 0).then_some(ns)
    }
}

/// The ports that read residuals and alarm events back.
struct Answers {
    residuals: Subscriber<ipc::Service, Residual, ()>,
    ready: Listener<ipc::Service>,
    alarms: Subscriber<ipc::Service, AlarmEvent, ()>,
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = text);
}

/// Runs `body` so that no panic crosses the C boundary; failures set the thread's last error.
fn guarded(body: impl FnOnce() -> Result<i32, (i32, String)>) -> i32 {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(code)) => code,
        Ok(Err((code, message))) => {
            set_last_error(&message);
            code
        }
        Err(_) => {
            set_last_error("internal error in the SITL shim (caught, nothing crossed into C)");
            SITL_SHIM_ERR_INTERNAL
        }
    }
}

fn transport_error(e: TransportError) -> (i32, String) {
    let code = match e {
        TransportError::IncompatibleType { .. } => SITL_SHIM_ERR_INCOMPATIBLE,
        TransportError::Name { .. } => SITL_SHIM_ERR_INVALID,
        _ => SITL_SHIM_ERR_TRANSPORT,
    };
    (code, e.to_string())
}

/// Copies the caller's `size` bytes of a struct that starts with its `u32` size into a value of the
/// library's layout, whose remaining fields keep `defaults`' values. Refuses a size below
/// `first_size` (a struct of a layout before sizes were carried, or an unset size) and a larger
/// struct whose fields unknown here are not zero (options this library cannot honour).
///
/// # Safety
/// `ptr` must point to at least as many readable bytes as its leading `u32` says.
unsafe fn read_sized<T: Copy>(
    what: &str,
    ptr: *const T,
    first_size: usize,
    defaults: T,
) -> Result<T, (i32, String)> {
    // SAFETY: the caller promises at least the leading u32 readable (the contract above);
    // unaligned, since C may place it anywhere
    let size = unsafe { ptr.cast::<u32>().read_unaligned() } as usize;
    let ours = std::mem::size_of::<T>();
    if size < first_size {
        return Err((
            SITL_SHIM_ERR_INVALID,
            format!(
                "{what}.size is {size}: start from {what}_init() (the header sets size), or rebuild against this header ({ours} bytes)"
            ),
        ));
    }
    // SAFETY: the caller promises `size` readable bytes at `ptr`; bytes have no alignment and
    // every value is valid
    let bytes = unsafe { std::slice::from_raw_parts(ptr.cast::<u8>(), size) };
    if bytes[size.min(ours)..].iter().any(|&b| b != 0) {
        return Err((
            SITL_SHIM_ERR_INVALID,
            format!(
                "{what} of {size} bytes set fields this library does not know (it reads {ours}): link the library of your header"
            ),
        ));
    }
    let mut value = defaults;
    // SAFETY: at most `size_of::<T>()` bytes into a `T` of our own (a plain repr(C) struct of
    // integers and a pointer, for which any bytes the caller's struct held are a value), from a
    // slice that does not overlap it
    unsafe {
        std::ptr::copy_nonoverlapping(
            bytes.as_ptr(),
            (&mut value as *mut T).cast::<u8>(),
            size.min(ours),
        )
    };
    Ok(value)
}

impl SitlShim {
    fn open(options: &SitlShimOptions) -> Result<SitlShim, (i32, String)> {
        let prefix = if options.prefix.is_null() {
            None
        } else {
            // SAFETY: a non-null prefix is NUL-terminated and readable (sitl_shim_open's contract)
            let text = unsafe { CStr::from_ptr(options.prefix) };
            Some(
                text.to_str()
                    .map_err(|_| (SITL_SHIM_ERR_INVALID, "prefix is not UTF-8".to_owned()))?
                    .to_owned(),
            )
        };
        let timeout = Duration::from_micros(options.timeout_us);
        // made first, so that a failed open drops it after the ports too
        let last_out = LastOut::new(prefix.as_deref()).map_err(transport_error)?;
        let transport = Transport::with_creation_timeout(prefix.as_deref(), timeout)
            .map_err(transport_error)?;
        transport.clean_up_dead_peers();
        let names = ServiceNames::for_instance(options.instance);
        let answers = if options.wait_for_residuals != 0 {
            Some(Answers {
                residuals: transport
                    .subscriber(Residuals, options.instance)
                    .map_err(transport_error)?,
                ready: transport
                    .listener(&names.residuals_ready)
                    .map_err(transport_error)?,
                alarms: transport
                    .subscriber(Alarms, options.instance)
                    .map_err(transport_error)?,
            })
        } else {
            None
        };
        Ok(SitlShim {
            frames: transport
                .publisher(Frames, options.instance)
                .map_err(transport_error)?,
            frames_ready: transport
                .notifier(&names.frames_ready)
                .map_err(transport_error)?,
            rendezvous: transport
                .rendezvous(options.instance)
                .map_err(transport_error)?,
            answers,
            _transport: transport,
            link: wire::frame::new_link_id(),
            published: (0, 0),
            observed: false,
            latest: None,
            sent: SendTimes::default(),
            round_trip_ns: 0,
            timeout,
            spin: Duration::from_micros(options.spin_us),
            stats: SitlShimStats::default(),
            _last_out: last_out,
        })
    }

    fn publish(&mut self, frame: &Frame) -> Result<i32, (i32, String)> {
        if frame.pwm_count as usize > wire::frame::MAX_CHANNELS {
            return Err((
                SITL_SHIM_ERR_INVALID,
                format!("pwm_count {} is above 32", frame.pwm_count),
            ));
        }
        let mut sample = self.frames.loan_uninit().map_err(|e| {
            (
                SITL_SHIM_ERR_TRANSPORT,
                format!("cannot loan a frame sample: {e:?}"),
            )
        })?;
        let sequence = self.published.0 + 1;
        let stamp = FrameStamp {
            round_trip_ns: std::mem::take(&mut self.round_trip_ns),
            ..FrameStamp::now(self.link, sequence, FrameStamp::COUNTS_SLEEPS)
        };
        self.sent.sent(&stamp);
        *sample.user_header_mut() = stamp;
        let delivered = sample.write_payload(*frame).send().map_err(|e| {
            (
                SITL_SHIM_ERR_TRANSPORT,
                format!("cannot send the frame: {e:?}"),
            )
        })?;
        self.published = (sequence, frame.frame_count);
        self.observed = delivered > 0;
        self.stats.published += 1;
        if delivered == 0 {
            self.stats.unobserved += 1;
        } else {
            self.rendezvous.wake_service(&self.frames_ready);
        }
        Ok(SITL_SHIM_OK)
    }

    fn answers(answers: &Option<Answers>) -> Result<&Answers, (i32, String)> {
        answers.as_ref().ok_or_else(|| {
            (
                SITL_SHIM_ERR_INVALID,
                "the shim was opened without wait_for_residuals: it reads no residuals or alarms"
                    .to_owned(),
            )
        })
    }

    /// Takes every residual that arrived; keeps the newest answer to this link's publishes and
    /// times it from its publish, for the next publish to report.
    fn drain(&mut self) -> Result<(), (i32, String)> {
        let residuals = &Self::answers(&self.answers)?.residuals;
        while let Some(sample) = residuals.receive().map_err(|e| {
            (
                SITL_SHIM_ERR_TRANSPORT,
                format!("cannot receive residuals: {e:?}"),
            )
        })? {
            if sample.link != self.link {
                self.stats.foreign += 1;
                continue;
            }
            self.stats.residuals += 1;
            if self.latest.is_none_or(|r| r.sequence < sample.sequence) {
                self.latest = Some(*sample);
                if let Some(sent_ns) = self.sent.of(sample.sequence) {
                    self.round_trip_ns = wire::sys::monotonic_ns().saturating_sub(sent_ns).max(1);
                }
            }
        }
        Ok(())
    }

    /// The answer to the latest publish, if it has arrived.
    fn current(&self) -> Option<Residual> {
        self.latest.filter(|r| r.sequence == self.published.0)
    }

    fn poll(&mut self, out: &mut Residual) -> Result<i32, (i32, String)> {
        self.drain()?;
        match self.latest {
            Some(r) => {
                *out = r;
                Ok(if r.sequence == self.published.0 {
                    SITL_SHIM_OK
                } else {
                    SITL_SHIM_STALE
                })
            }
            None => Ok(SITL_SHIM_NO_DATA),
        }
    }

    /// The oldest alarm event not yet taken, from this instance's service.
    fn poll_alarm(&mut self, out: &mut AlarmEvent) -> Result<i32, (i32, String)> {
        let alarms = &Self::answers(&self.answers)?.alarms;
        match alarms.receive().map_err(|e| {
            (
                SITL_SHIM_ERR_TRANSPORT,
                format!("cannot receive alarm events: {e:?}"),
            )
        })? {
            Some(sample) => {
                *out = *sample;
                Ok(SITL_SHIM_OK)
            }
            None => Ok(SITL_SHIM_NO_DATA),
        }
    }

    fn wait(
        &mut self,
        frame_count: u32,
        timeout: Duration,
        out: &mut Residual,
    ) -> Result<i32, (i32, String)> {
        Self::answers(&self.answers)?;
        match self.published {
            (0, _) => {
                return Err((
                    SITL_SHIM_ERR_INVALID,
                    "sitl_shim_wait_residual: nothing was published yet".to_owned(),
                ));
            }
            (_, latest) if latest != frame_count => {
                return Err((
                    SITL_SHIM_ERR_INVALID,
                    format!(
                        "sitl_shim_wait_residual: frame_count {frame_count} is not the latest publish's ({latest}): only the latest publish is answered"
                    ),
                ));
            }
            _ => {}
        }
        let start = Instant::now();
        let deadline = start + timeout;
        // a service that busy-polls answers without a wake-up: so does this wait (hard real time),
        // as long as a service received the frame (the mark of one that died stays)
        let spin_until = if self.observed && self.rendezvous.service_spins() {
            deadline
        } else {
            start + self.spin.min(timeout)
        };
        // yield while spinning only to a service that needs this core
        let here = wire::sys::current_cpu();
        let yielding = self
            .rendezvous
            .service_cpu()
            .is_none_or(|cpu| Some(cpu) == here);
        loop {
            self.drain()?;
            if let Some(r) = self.current() {
                *out = r;
                return Ok(SITL_SHIM_OK);
            }
            let now = Instant::now();
            if now < spin_until {
                if yielding {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
                continue;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                self.stats.timeouts += 1;
                return Ok(SITL_SHIM_TIMEOUT);
            }
            let answers = Self::answers(&self.answers)?;
            self.rendezvous
                .sleep(Sleeper::Subscriber, &answers.ready, left, || {
                    answers
                        .residuals
                        .has_samples()
                        .map_err(|e| TransportError::Wait(format!("{e:?}")))
                })
                .map_err(|e| {
                    (
                        SITL_SHIM_ERR_TRANSPORT,
                        format!("cannot wait for a residual: {e}"),
                    )
                })?;
        }
    }
}

/// Opens the shim for one SITL instance and stores it in `*out`. Returns `SITL_SHIM_OK` or an
/// error code (`*out` is then null). Reads `options->size` bytes of the options (see
/// SitlShimOptions).
///
/// # Safety
/// `options` and `out` must be null or valid, `options` for `options->size` bytes;
/// `options->prefix` must be null or NUL-terminated.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn sitl_shim_open(
    options: *const SitlShimOptions,
    out: *mut *mut SitlShim,
) -> i32 {
    guarded(|| {
        if out.is_null() || options.is_null() {
            return Err((
                SITL_SHIM_ERR_NULL,
                "sitl_shim_open: options and out must not be null".to_owned(),
            ));
        }
        // SAFETY: `out` is not null, and valid for a write (the contract above)
        unsafe { *out = std::ptr::null_mut() };
        set_log_level(LogLevel::Error);
        // SAFETY: `options` is not null, and valid for its `size` bytes (the contract above)
        let options = unsafe {
            read_sized(
                "sitl_shim_options",
                options,
                SitlShimOptions::FIRST_SIZE,
                SitlShimOptions::new(),
            )
        }?;
        let shim = SitlShim::open(&options)?;
        // SAFETY: as above; the box is the caller's until sitl_shim_close takes it back
        unsafe { *out = Box::into_raw(Box::new(shim)) };
        Ok(SITL_SHIM_OK)
    })
}

/// Publishes one frame. Returns at once whether or not an observer service is running.
///
/// # Safety
/// `shim` must be null or from `sitl_shim_open`; `frame` must be null or valid.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn sitl_shim_publish(shim: *mut SitlShim, frame: *const Frame) -> i32 {
    guarded(|| {
        // SAFETY: the caller passes null or a live shim from sitl_shim_open and null or a valid
        // frame, neither aliased during the call (the contract above)
        let (Some(shim), Some(frame)) = (unsafe { shim.as_mut() }, unsafe { frame.as_ref() })
        else {
            return Err((
                SITL_SHIM_ERR_NULL,
                "sitl_shim_publish: shim and frame must not be null".to_owned(),
            ));
        };
        shim.publish(frame)
    })
}

/// Copies the newest residual received so far that answers one of this shim's publishes into
/// `*out`: `SITL_SHIM_OK` if it answers the latest publish, `SITL_SHIM_STALE` if an earlier one,
/// `SITL_SHIM_NO_DATA` when none has arrived yet. Never blocks.
///
/// # Safety
/// `shim` must be null or from `sitl_shim_open`; `out` must be null or valid.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn sitl_shim_poll_residual(shim: *mut SitlShim, out: *mut Residual) -> i32 {
    guarded(|| {
        // SAFETY: the caller passes null or a live shim from sitl_shim_open and null or a valid
        // residual, neither aliased during the call (the contract above)
        let (Some(shim), Some(out)) = (unsafe { shim.as_mut() }, unsafe { out.as_mut() }) else {
            return Err((
                SITL_SHIM_ERR_NULL,
                "sitl_shim_poll_residual: shim and out must not be null".to_owned(),
            ));
        };
        shim.poll(out)
    })
}

/// Copies the oldest alarm event not yet taken (a raise or a clear of one of the observer's
/// alarms, in the frame it was decided) into `*out`: `SITL_SHIM_OK`, or `SITL_SHIM_NO_DATA` when
/// there is none. Never blocks. Events come in order; a shim that takes none for 64 events loses
/// the oldest. Needs `wait_for_residuals` (`SITL_SHIM_ERR_INVALID` otherwise).
///
/// # Safety
/// `shim` must be null or from `sitl_shim_open`; `out` must be null or valid.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn sitl_shim_poll_alarm(shim: *mut SitlShim, out: *mut AlarmEvent) -> i32 {
    guarded(|| {
        // SAFETY: null, or a live shim and a valid event, unaliased (the contract above)
        let (Some(shim), Some(out)) = (unsafe { shim.as_mut() }, unsafe { out.as_mut() }) else {
            return Err((
                SITL_SHIM_ERR_NULL,
                "sitl_shim_poll_alarm: shim and out must not be null".to_owned(),
            ));
        };
        shim.poll_alarm(out)
    })
}

/// Writes line `line` of what a ground station is told of `event` into `out`, NUL-terminated and
/// cut at `size - 1` bytes (51 bytes hold a whole MAVLink STATUSTEXT): line 0 the event
/// (`observer: gps alarm raised at 61.72 s`), line 1 a raise's evidence
/// (`observer: gps jump gps_step_n 9.1/4.0`). `SITL_SHIM_OK`, or `SITL_SHIM_NO_DATA` (and an
/// empty `out`) past the event's last line. Allocates nothing: call it from the autopilot's loop.
///
/// # Safety
/// `event` must be null or valid; `out` must be null or valid for `size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn sitl_shim_alarm_text(
    event: *const AlarmEvent,
    line: u32,
    out: *mut c_char,
    size: usize,
) -> i32 {
    guarded(|| {
        // SAFETY: null or a valid event (the contract above)
        let (Some(event), false) = (unsafe { event.as_ref() }, out.is_null()) else {
            return Err((
                SITL_SHIM_ERR_NULL,
                "sitl_shim_alarm_text: event and out must not be null".to_owned(),
            ));
        };
        if size == 0 {
            return Err((
                SITL_SHIM_ERR_INVALID,
                "sitl_shim_alarm_text: size is 0, no room for the NUL".to_owned(),
            ));
        }
        // SAFETY: `out` is not null and valid for `size` bytes, written only through this slice
        let out = unsafe { std::slice::from_raw_parts_mut(out.cast::<u8>(), size) };
        let text = event.ground_text(line as usize);
        let mut cut = CutText { out, len: 0 };
        if let Some(text) = text {
            use std::fmt::Write;
            // a CutText never fails: what does not fit is left out
            let _ = write!(cut, "{text}");
        }
        let end = cut.len;
        cut.out[end] = 0;
        Ok(if text.is_some() {
            SITL_SHIM_OK
        } else {
            SITL_SHIM_NO_DATA
        })
    })
}

/// A text written into a caller's buffer, cut where it fills (one byte is kept for the NUL).
struct CutText<'a> {
    out: &'a mut [u8],
    len: usize,
}

impl std::fmt::Write for CutText<'_> {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let room = self.out.len() - 1 - self.len;
        let take = s.len().min(room);
        self.out[self.len..self.len + take].copy_from_slice(&s.as_bytes()[..take]);
        self.len += take;
        Ok(())
    }
}

/// Waits at most `timeout_us` (0: the open timeout) for the answer to the latest publish and copies
/// it into `*out`: `SITL_SHIM_OK`, or `SITL_SHIM_TIMEOUT`. The answer is matched by the publish's
/// link and sequence (echoed in the residual), not by `frame_count`, so a resent or restarted
/// count never returns an older answer; `frame_count` must be the latest publish's
/// (`SITL_SHIM_ERR_INVALID` otherwise, as before anything is published).
///
/// # Safety
/// `shim` must be null or from `sitl_shim_open`; `out` must be null or valid.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn sitl_shim_wait_residual(
    shim: *mut SitlShim,
    frame_count: u32,
    timeout_us: u64,
    out: *mut Residual,
) -> i32 {
    guarded(|| {
        // SAFETY: the caller passes null or a live shim from sitl_shim_open and null or a valid
        // residual, neither aliased during the call (the contract above)
        let (Some(shim), Some(out)) = (unsafe { shim.as_mut() }, unsafe { out.as_mut() }) else {
            return Err((
                SITL_SHIM_ERR_NULL,
                "sitl_shim_wait_residual: shim and out must not be null".to_owned(),
            ));
        };
        let timeout = if timeout_us == 0 {
            shim.timeout
        } else {
            Duration::from_micros(timeout_us)
        };
        shim.wait(frame_count, timeout, out)
    })
}

/// Copies the shim's counters into `*out`, its first `out->size` bytes (see SitlShimStats).
///
/// # Safety
/// `shim` must be null or from `sitl_shim_open`; `out` must be null or valid for `out->size`
/// bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn sitl_shim_stats(shim: *const SitlShim, out: *mut SitlShimStats) -> i32 {
    guarded(|| {
        // SAFETY: the caller passes null or a live shim from sitl_shim_open (the contract above)
        let (Some(shim), false) = (unsafe { shim.as_ref() }, out.is_null()) else {
            return Err((
                SITL_SHIM_ERR_NULL,
                "sitl_shim_stats: shim and out must not be null".to_owned(),
            ));
        };
        // SAFETY: `out` is not null and valid for its leading `size` field (the contract above)
        let size = unsafe { out.cast::<u32>().read_unaligned() } as usize;
        if size < SitlShimStats::FIRST_SIZE {
            return Err((
                SITL_SHIM_ERR_INVALID,
                format!(
                    "sitl_shim_stats.size is {size}: start from sitl_shim_stats_init() (the header sets size)"
                ),
            ));
        }
        let bytes = size.min(std::mem::size_of::<SitlShimStats>());
        let mut stats = shim.stats;
        stats.size = size as u32;
        // SAFETY: at most the caller's `size` bytes, which it promises writable, from our own
        // value, which does not overlap them
        unsafe {
            std::ptr::copy_nonoverlapping(
                (&stats as *const SitlShimStats).cast::<u8>(),
                out.cast::<u8>(),
                bytes,
            )
        };
        Ok(SITL_SHIM_OK)
    })
}

/// The text of the last error on this thread (empty if none); valid until the next failing call
/// on this thread. Never null.
#[unsafe(no_mangle)]
pub extern "C" fn sitl_shim_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// Closes the shim and releases its ports. Null is accepted and ignored.
///
/// # Safety
/// `shim` must be null or from `sitl_shim_open`, and not used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn sitl_shim_close(shim: *mut SitlShim) {
    if !shim.is_null() {
        // SAFETY: a non-null shim is the box sitl_shim_open made, not used after this call (the
        // contract above)
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(shim) })));
    }
}
