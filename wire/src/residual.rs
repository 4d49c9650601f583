//! The observer's answer to one frame: its state estimate, the measurement it used, the residual
//! of each output channel, and whether the frame was taken.

use iceoryx2::prelude::ZeroCopySend;

/// Number of observer states: `[n, e, d, vn, ve, vd, p, q, r, roll, pitch, yaw]`.
pub const STATES: usize = 12;
/// Number of output channels the observer can measure, in this order: the sensors
/// `gps_n gps_e gps_d gps_vn gps_ve gps_vd baro_alt gyro_x gyro_y gyro_z accel_x accel_y accel_z
/// ahrs_roll ahrs_pitch ahrs_yaw`, then the true state `n e d vn ve vd p q r roll pitch yaw`
/// (the observer crate's `output::Output`).
pub const OUTPUTS: usize = 28;
const _: () = assert!(
    STATES == 12 && OUTPUTS == 28,
    "the arrays below are written out as 12 and 28 for the C header"
);

/// What the service did with a frame.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The first frame of a run: the observer started at the measurement.
    Initialising = 0,
    /// The frame was taken; the residual is meaningful.
    Ok = 1,
    /// The frame was refused (see the reason); the observer is unchanged.
    Rejected = 2,
    /// The frame broke continuity (a restart, a reset, a gap): the observer started again from it.
    Reinitialised = 3,
}

/// Why a frame was refused or forced a re-initialisation; with status `SITL_STATUS_OK`, what was
/// unusual about a frame that was taken (only `SITL_REJECT_REASON_FRAME_GAP`: frames were missed and the
/// observer stepped across the longer interval).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RejectReason {
    /// Nothing to report.
    None = 0,
    /// A state value is NaN or infinite.
    NonFinite = 1,
    /// A motor PWM is outside the configured range.
    PwmOutOfRange = 2,
    /// A motor channel is not driven (PWM 0).
    UndrivenMotor = 3,
    /// Physics time went backwards (a SITL physics reset: re-initialised) or stood still (refused).
    TimeBackwards = 4,
    /// `frame_count` went down (a SITL restart).
    FrameCountDecreased = 5,
    /// Frames were missed (taken, stepped across), or the period exceeded the limit
    /// (re-initialised).
    FrameGap = 6,
    /// The frame repeats the previous frame's `frame_count` (published twice).
    Repeated = 7,
    /// A measured channel's sensor group is not marked valid in the frame (no GPS fix yet, say).
    SensorMissing = 8,
}

impl Status {
    /// Every status, in value order.
    /// cbindgen:ignore
    pub const ALL: [Status; 4] = [
        Status::Initialising,
        Status::Ok,
        Status::Rejected,
        Status::Reinitialised,
    ];

    /// The status a raw wire value stands for, if any.
    pub fn from_raw(raw: u32) -> Option<Status> {
        Status::ALL.into_iter().find(|s| *s as u32 == raw)
    }

    /// Its name, as `residuals.csv` and the dashboards write it.
    pub fn name(self) -> &'static str {
        match self {
            Status::Initialising => "initialising",
            Status::Ok => "ok",
            Status::Rejected => "rejected",
            Status::Reinitialised => "reinitialised",
        }
    }
}

impl RejectReason {
    /// How many reasons there are (their values run from 0 to one less).
    pub const COUNT: usize = 9;

    /// Every reason, in value order.
    /// cbindgen:ignore
    pub const ALL: [RejectReason; RejectReason::COUNT] = [
        RejectReason::None,
        RejectReason::NonFinite,
        RejectReason::PwmOutOfRange,
        RejectReason::UndrivenMotor,
        RejectReason::TimeBackwards,
        RejectReason::FrameCountDecreased,
        RejectReason::FrameGap,
        RejectReason::Repeated,
        RejectReason::SensorMissing,
    ];

    /// Its name, as `residuals.csv`, the report and the dashboards write it.
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::None => "none",
            RejectReason::NonFinite => "non-finite",
            RejectReason::PwmOutOfRange => "pwm-out-of-range",
            RejectReason::UndrivenMotor => "undriven-motor",
            RejectReason::TimeBackwards => "time-backwards",
            RejectReason::FrameCountDecreased => "frame-count-decreased",
            RejectReason::FrameGap => "frame-gap",
            RejectReason::Repeated => "repeated",
            RejectReason::SensorMissing => "sensor-missing",
        }
    }

    /// The reason a raw wire value stands for, if any.
    pub fn from_raw(raw: u32) -> Option<RejectReason> {
        RejectReason::ALL.into_iter().find(|r| *r as u32 == raw)
    }
}

/// The fault classes an alarm names, as bits of a residual's `alarms` (`SITL_ALARM_*`). The
/// observer's detector names one of them at a time, by the signatures its module documents
/// (`observer::detection`).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Alarm {
    /// A GPS fault (a glitch: the fix jumps).
    Gps = 1 << 0,
    /// A barometer fault (a drift).
    Baro = 1 << 1,
    /// A gyro fault (added noise).
    Gyro = 1 << 2,
    /// An accelerometer fault (a bias).
    Accel = 1 << 3,
    /// The autopilot's attitude estimate disagrees with the model.
    Attitude = 1 << 4,
    /// A motor or propeller fault (thrust lost).
    Actuator = 1 << 5,
    /// The residuals break the model with no sensor's signature.
    Unexplained = 1 << 6,
}

impl Alarm {
    /// How many classes there are.
    pub const COUNT: usize = 7;

    /// Every class, in bit order.
    /// cbindgen:ignore
    pub const ALL: [Alarm; Alarm::COUNT] = [
        Alarm::Gps,
        Alarm::Baro,
        Alarm::Gyro,
        Alarm::Accel,
        Alarm::Attitude,
        Alarm::Actuator,
        Alarm::Unexplained,
    ];

    /// Its bit in [`Residual::alarms`].
    pub const fn bit(self) -> u64 {
        self as u64
    }

    /// Its position in [`Alarm::ALL`] (and its bit's).
    pub const fn index(self) -> usize {
        (self as u32).trailing_zeros() as usize
    }

    /// The classes whose bits `alarms` sets, in bit order.
    pub fn in_bits(alarms: u64) -> impl Iterator<Item = Alarm> {
        Alarm::ALL
            .into_iter()
            .filter(move |c| alarms & c.bit() != 0)
    }

    /// Lowercase name, as logs, files, flags and dashboards write it.
    pub const fn name(self) -> &'static str {
        match self {
            Alarm::Gps => "gps",
            Alarm::Baro => "baro",
            Alarm::Gyro => "gyro",
            Alarm::Accel => "accel",
            Alarm::Attitude => "attitude",
            Alarm::Actuator => "actuator",
            Alarm::Unexplained => "unexplained",
        }
    }

    /// The class of that name.
    pub fn named(name: &str) -> Option<Alarm> {
        Alarm::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The classes standing in `alarms`, as `gps+baro` (`-` for none).
    pub fn names(alarms: u64) -> String {
        let names: Vec<&str> = Alarm::in_bits(alarms).map(Alarm::name).collect();
        if names.is_empty() {
            "-".to_owned()
        } else {
            names.join("+")
        }
    }
}

impl std::fmt::Display for Alarm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The test whose response opened an alarm's decision (`AlarmEvent::test`).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlarmTest {
    /// None: a clear, or an alarm no test raised (the model-fit check's `unexplained`).
    None = 0,
    /// The step test on a residual's departure from its baseline, in sigmas.
    Jump = 1,
    /// Page's CUSUM of the departure's block means.
    Cusum = 2,
    /// The variance test on the frame-to-frame step, as a variance ratio.
    Variance = 3,
    /// A single frame-to-frame step, in sigmas.
    Onset = 4,
}

impl AlarmTest {
    /// Every test, in value order.
    /// cbindgen:ignore
    pub const ALL: [AlarmTest; 5] = [
        AlarmTest::None,
        AlarmTest::Jump,
        AlarmTest::Cusum,
        AlarmTest::Variance,
        AlarmTest::Onset,
    ];

    /// Lowercase name, as logs and dashboards write it.
    pub const fn name(self) -> &'static str {
        match self {
            AlarmTest::None => "none",
            AlarmTest::Jump => "jump",
            AlarmTest::Cusum => "cusum",
            AlarmTest::Variance => "variance",
            AlarmTest::Onset => "onset",
        }
    }

    /// The test of value `value`, if any.
    pub fn from_u32(value: u32) -> Option<AlarmTest> {
        AlarmTest::ALL.get(value as usize).copied()
    }
}

/// The residuals an alarm's test can fire on, by `AlarmEvent::signal`: the 16 sensor channels
/// in the order of `Residual::y`, then the structured residuals.
/// cbindgen:ignore
pub const SIGNAL_NAMES: [&str; 21] = [
    "gps_n",
    "gps_e",
    "gps_d",
    "gps_vn",
    "gps_ve",
    "gps_vd",
    "baro_alt",
    "gyro_x",
    "gyro_y",
    "gyro_z",
    "accel_x",
    "accel_y",
    "accel_z",
    "ahrs_roll",
    "ahrs_pitch",
    "ahrs_yaw",
    "gps_step_n",
    "gps_step_e",
    "gps_step_d",
    "baro_gps",
    "accel_gps",
];

/// `AlarmEvent::signal` when no test raised the alarm.
pub const NO_SIGNAL: u32 = u32::MAX;

/// A raise or a clear of an alarm, published on the instance's alarm service
/// (`sitl/N/alarms`; `sitl_shim_poll_alarm` in C) in the frame where it is decided, so
/// that a dashboard need not scan every residual. A raise carries its evidence: which test of
/// which residual opened the decision, its statistic and its threshold.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sitl_observer::AlarmEvent@2")]
pub struct AlarmEvent {
    /// SITL instance.
    pub instance: u32,
    /// The `frame_count` of the frame whose residual decided it.
    pub frame_count: u32,
    /// That frame's physics time, us.
    pub time_us: u64,
    /// The class, as its `SITL_ALARM_*` bit.
    pub alarm: u64,
    /// 1: raised; 0: cleared.
    pub raised: u32,
    /// The test that opened the raise's decision: a `SITL_ALARM_TEST_*` value
    /// (`SITL_ALARM_TEST_NONE` for a clear).
    pub test: u32,
    /// The alarms standing after it (the residual's `alarms`).
    pub alarms: u64,
    /// For an `unexplained` alarm raised beside another, the `SITL_ALARM_*` bits of the classes
    /// it could not tell apart; zero otherwise.
    pub candidates: u64,
    /// The residual the test responded on: 0-15 the sensor channels in the order of
    /// `SitlResidual.y` (gps_n ... ahrs_yaw), 16-18 the GPS fix steps (n, e, d), 19 the
    /// barometer's disagreement with the GPS height; `UINT32_MAX` with no test.
    pub signal: u32,
    /// Zero.
    pub reserved: u32,
    /// The test's statistic at that frame (sigmas, a CUSUM sum or a variance ratio; NaN with no
    /// test).
    pub statistic: f64,
    /// Its threshold, in the same unit (NaN with no test).
    pub threshold: f64,
}

impl AlarmEvent {
    /// An event with no evidence: a clear, or a raise no test made.
    pub fn bare(
        instance: u32,
        frame_count: u32,
        time_us: u64,
        alarm: u64,
        raised: bool,
    ) -> AlarmEvent {
        AlarmEvent {
            instance,
            frame_count,
            time_us,
            alarm,
            raised: u32::from(raised),
            test: AlarmTest::None as u32,
            alarms: 0,
            candidates: 0,
            signal: NO_SIGNAL,
            reserved: 0,
            statistic: f64::NAN,
            threshold: f64::NAN,
        }
    }

    /// Its evidence in words: `onset of accel_z at 24.17 (threshold 4.00)`, plus `, accel or
    /// actuator` for the candidates; empty with none.
    pub fn evidence(&self) -> String {
        self.evidence_after("").to_string()
    }

    /// [`AlarmEvent::evidence`] after `prefix`, written where it is formatted (no allocation);
    /// nothing at all, the prefix neither, when there is none.
    pub fn evidence_after(&self, prefix: &'static str) -> EvidenceText<'_> {
        EvidenceText {
            event: self,
            prefix,
        }
    }

    /// Line `line` of what a ground station is told of this event, each line one STATUSTEXT of
    /// at most [`GROUND_TEXT_CHARS`] once cut there: line 0 the event
    /// (`observer: gps alarm raised at 61.72 s`), line 1 a raise's evidence in short
    /// (`observer: gps jump gps_step_n 9.1/4.0`; an unexplained alarm's candidates in place of its
    /// class: `observer: accel|actuator? onset accel_z 24.2/4.0`). `None` past the last line.
    pub fn ground_text(&self, line: usize) -> Option<GroundText<'_>> {
        let has = match line {
            0 => true,
            1 => self.firing().is_some(),
            _ => false,
        };
        has.then_some(GroundText { event: self, line })
    }

    /// The class's name (of the lowest bit of `alarm`; `unknown` with none).
    fn class_name(&self) -> &'static str {
        Alarm::in_bits(self.alarm)
            .next()
            .map_or("unknown", Alarm::name)
    }

    /// The test and the residual it fired on, if the event has them.
    fn firing(&self) -> Option<(AlarmTest, &'static str)> {
        let test = AlarmTest::from_u32(self.test).filter(|t| *t != AlarmTest::None)?;
        Some((test, SIGNAL_NAMES.get(self.signal as usize)?))
    }
}

/// An alarm event's evidence, as [`AlarmEvent::evidence_after`] writes it.
#[derive(Debug, Clone, Copy)]
pub struct EvidenceText<'a> {
    event: &'a AlarmEvent,
    prefix: &'static str,
}

impl std::fmt::Display for EvidenceText<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let e = self.event;
        let firing = e.firing();
        if firing.is_none() && e.candidates == 0 {
            return Ok(());
        }
        f.write_str(self.prefix)?;
        if let Some((test, signal)) = firing {
            let (name, s, t) = (test.name(), e.statistic, e.threshold);
            write!(f, "{name} of {signal} at {s:.2} (threshold {t:.2})")?;
            if e.candidates != 0 {
                f.write_str(", ")?;
            }
        }
        for (k, class) in Alarm::in_bits(e.candidates).enumerate() {
            f.write_str(if k > 0 { " or " } else { "" })?;
            f.write_str(class.name())?;
        }
        Ok(())
    }
}

/// The characters a ground station's text holds (MAVLink's STATUSTEXT).
pub const GROUND_TEXT_CHARS: usize = 50;

/// A line of an alarm event's ground-station text, as [`AlarmEvent::ground_text`] writes it
/// (ASCII; longer than [`GROUND_TEXT_CHARS`] only when the candidates are many: cut it there).
#[derive(Debug, Clone, Copy)]
pub struct GroundText<'a> {
    event: &'a AlarmEvent,
    line: usize,
}

impl std::fmt::Display for GroundText<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let e = self.event;
        let class = e.class_name();
        if self.line == 0 {
            let verb = if e.raised == 1 { "raised" } else { "cleared" };
            let t = e.time_us as f64 * 1e-6;
            return write!(f, "observer: {class} alarm {verb} at {t:.2} s");
        }
        let Some((test, signal)) = e.firing() else {
            return Ok(());
        };
        f.write_str("observer: ")?;
        if e.candidates == 0 {
            f.write_str(class)?;
        } else {
            // an unexplained alarm is said by its candidates, first, for a text may be cut
            for (k, c) in Alarm::in_bits(e.candidates).enumerate() {
                f.write_str(if k == 0 { "" } else { "|" })?;
                f.write_str(c.name())?;
            }
            f.write_str("?")?;
        }
        let (name, s, t) = (test.name(), e.statistic, e.threshold);
        write!(f, " {name} {signal} {s:.1}/{t:.1}")
    }
}

impl Default for AlarmEvent {
    fn default() -> AlarmEvent {
        AlarmEvent::bare(0, 0, 0, 0, false)
    }
}

/// The residual of one frame. `xhat` holds the 12 states in the order `n e d vn ve vd p q r roll
/// pitch yaw`; `y` and `r` the 28 output channels in the order `gps_n gps_e gps_d gps_vn gps_ve
/// gps_vd baro_alt gyro_x gyro_y gyro_z accel_x accel_y accel_z ahrs_roll ahrs_pitch ahrs_yaw`,
/// then the true state `n e d vn ve vd p q r roll pitch yaw`. Fields are ordered so that
/// `repr(C)` inserts no padding.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sitl_observer::Residual@4")]
pub struct Residual {
    /// SITL instance the frame came from.
    pub instance: u32,
    /// The `frame_count` of the frame this answers.
    pub frame_count: u32,
    /// That frame's physics time, us.
    pub time_us: u64,
    /// What became of the frame: a `SITL_STATUS_*` value.
    pub status: u32,
    /// Why, when it was refused or restarted the observer: a `SITL_REJECT_REASON_*` value.
    pub reason: u32,
    /// Fault alarms standing after this frame, one `SITL_ALARM_*` bit per class (0: none).
    pub alarms: u64,
    /// The service's compute time for this frame, ns.
    pub compute_ns: u64,
    /// Observer state estimate `xe + xhat`, yaw wrapped to [-pi, pi).
    pub xhat: [f64; 12],
    /// Measurement y per output channel (NaN where a channel is not measured).
    pub y: [f64; 28],
    /// Residual `C xhat + D du - dy` per output channel, angles wrapped (NaN where not measured):
    /// what the model expected the channel to read, minus what it read.
    pub r: [f64; 28],
    /// The link whose publish this answers (the link the shim stamped on the frame; 0 offline).
    pub link: u64,
    /// Which of that link's publishes it answers (its sequence number, as the shim stamped it).
    pub sequence: u64,
    /// The SITL side's round trip the shim reported with this frame: from an earlier publish of
    /// the link to the shim holding its answer, ns (0: none reported).
    pub round_trip_ns: u64,
}

impl Residual {
    /// The answer to a frame before any computation: status initialising, values NaN.
    pub const fn pending(instance: u32, frame_count: u32, time_us: u64) -> Residual {
        Residual {
            instance,
            frame_count,
            time_us,
            status: Status::Initialising as u32,
            reason: RejectReason::None as u32,
            alarms: 0,
            compute_ns: 0,
            xhat: [f64::NAN; STATES],
            y: [f64::NAN; OUTPUTS],
            r: [f64::NAN; OUTPUTS],
            link: 0,
            sequence: 0,
            round_trip_ns: 0,
        }
    }

    /// Marks this as the answer to the publish `stamp` stands for (its link and sequence), with
    /// the round trip the stamp reports.
    pub fn answers(&mut self, stamp: &crate::FrameStamp) {
        self.link = stamp.link;
        self.sequence = stamp.sequence;
        self.round_trip_ns = stamp.round_trip_ns;
    }

    /// The status, if the raw value is a known one.
    pub fn status(&self) -> Option<Status> {
        Status::from_raw(self.status)
    }

    /// The reason, if the raw value is a known one.
    pub fn reason(&self) -> Option<RejectReason> {
        RejectReason::from_raw(self.reason)
    }

    /// The status, then `/reason` when there is one (`ok`, `rejected/pwm-out-of-range`,
    /// `ok/frame-gap`), as `residuals.csv` and `watch` write it.
    pub fn status_text(&self) -> String {
        let status = self.status().map_or("unknown", Status::name);
        match self.reason() {
            Some(RejectReason::None) => status.to_owned(),
            Some(reason) => format!("{status}/{}", reason.name()),
            None => format!("{status}/unknown"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn layout_is_pinned() {
        assert_eq!(size_of::<Residual>(), 608);
        assert_eq!(align_of::<Residual>(), 8);
        assert_eq!(offset_of!(Residual, instance), 0);
        assert_eq!(offset_of!(Residual, frame_count), 4);
        assert_eq!(offset_of!(Residual, time_us), 8);
        assert_eq!(offset_of!(Residual, status), 16);
        assert_eq!(offset_of!(Residual, reason), 20);
        assert_eq!(offset_of!(Residual, alarms), 24);
        assert_eq!(offset_of!(Residual, compute_ns), 32);
        assert_eq!(offset_of!(Residual, xhat), 40);
        assert_eq!(offset_of!(Residual, y), 136);
        assert_eq!(offset_of!(Residual, r), 360);
        assert_eq!(offset_of!(Residual, link), 584);
        assert_eq!(offset_of!(Residual, sequence), 592);
        assert_eq!(offset_of!(Residual, round_trip_ns), 600);
        assert_eq!(
            // SAFETY: reading the name the derive wrote; the layout it stands for is pinned above
            unsafe { <Residual as iceoryx2::prelude::ZeroCopySend>::type_name() },
            "sitl_observer::Residual@4"
        );
    }

    #[test]
    fn alarm_event_layout_is_pinned() {
        assert_eq!(size_of::<AlarmEvent>(), 72);
        assert_eq!(offset_of!(AlarmEvent, time_us), 8);
        assert_eq!(offset_of!(AlarmEvent, alarm), 16);
        assert_eq!(offset_of!(AlarmEvent, raised), 24);
        assert_eq!(offset_of!(AlarmEvent, test), 28);
        assert_eq!(offset_of!(AlarmEvent, alarms), 32);
        assert_eq!(offset_of!(AlarmEvent, candidates), 40);
        assert_eq!(offset_of!(AlarmEvent, signal), 48);
        assert_eq!(offset_of!(AlarmEvent, statistic), 56);
        assert_eq!(offset_of!(AlarmEvent, threshold), 64);
        assert_eq!(
            // SAFETY: reading the name the derive wrote; the layout it stands for is pinned above
            unsafe { <AlarmEvent as iceoryx2::prelude::ZeroCopySend>::type_name() },
            "sitl_observer::AlarmEvent@2"
        );
        for (i, t) in AlarmTest::ALL.into_iter().enumerate() {
            assert_eq!(AlarmTest::from_u32(i as u32), Some(t));
        }
        let mut e = AlarmEvent::bare(0, 1, 2, Alarm::Unexplained.bit(), true);
        assert_eq!(e.evidence(), "");
        (e.test, e.signal, e.statistic, e.threshold) = (AlarmTest::Onset as u32, 12, 24.17, 4.0);
        e.candidates = Alarm::Accel.bit() | Alarm::Actuator.bit();
        assert_eq!(
            e.evidence(),
            "onset of accel_z at 24.17 (threshold 4.00), accel or actuator"
        );
        let lines: Vec<String> = (0..3)
            .filter_map(|k| e.ground_text(k).map(|t| t.to_string()))
            .collect();
        assert_eq!(
            lines,
            [
                "observer: unexplained alarm raised at 0.00 s",
                "observer: accel|actuator? onset accel_z 24.2/4.0"
            ]
        );
        let clear = AlarmEvent::bare(0, 1, 61_726_000, Alarm::Gps.bit(), false);
        assert_eq!(
            clear.ground_text(0).unwrap().to_string(),
            "observer: gps alarm cleared at 61.73 s"
        );
        assert!(clear.ground_text(1).is_none());
        let bits: Vec<u64> = Alarm::ALL.iter().map(|a| a.bit()).collect();
        assert_eq!(bits, (0..7).map(|i| 1u64 << i).collect::<Vec<_>>());
        for (i, class) in Alarm::ALL.into_iter().enumerate() {
            assert_eq!(class.index(), i);
            assert_eq!(Alarm::named(class.name()), Some(class));
        }
        assert_eq!(Alarm::names(0), "-");
        assert_eq!(
            Alarm::names(Alarm::Gps.bit() | Alarm::Actuator.bit()),
            "gps+actuator"
        );
    }

    #[test]
    fn raw_codes_round_trip() {
        for s in [
            Status::Initialising,
            Status::Ok,
            Status::Rejected,
            Status::Reinitialised,
        ] {
            assert_eq!(Status::from_raw(s as u32), Some(s));
        }
        for raw in 0..9 {
            assert_eq!(RejectReason::from_raw(raw).map(|r| r as u32), Some(raw));
        }
        for (i, r) in RejectReason::ALL.into_iter().enumerate() {
            assert_eq!(r as usize, i, "{}", r.name());
        }
        assert_eq!(Status::from_raw(99), None);
        assert_eq!(RejectReason::from_raw(9), None);
    }
}
