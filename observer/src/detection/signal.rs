//! The residuals the detector tests: the observer's residual of each sensor channel, and two
//! structured residuals that involve one sensor alone, so that a fault of any other sensor
//! leaves them unchanged (analytical redundancy; J. Gertler, "Fault Detection and Diagnosis in
//! Engineering Systems", 1998, ch. 6, parity relations):
//!
//! - `gps_step_n/e/d`, at each new GPS fix: the position's change since the last fix minus the
//!   trapezoidal integral of the fix's own velocity, `dp - (v + v_last) dt / 2`. It is a few
//!   decimetres of noise in flight and jumps by a glitch's size on the fix where it starts.
//! - `baro_gps`, at each new GPS fix: the barometric altitude's mean since the last fix, plus the
//!   GPS height at the interval's middle, plus the GPS lag times its down velocity: the
//!   disagreement of the two height sensors, whatever the observer estimates. The GPS lag is
//!   learnt by calibration (the least-squares fit of the disagreement on the down velocity).
//!   The GPS height is the fixes' down position smoothed by their own down velocity
//!   ([`GpsHeight`]), as a receiver smooths its code range by its carrier (R. Hatch, 1982): a
//!   fix's position is noisier than its velocity integrated over a few seconds, and the
//!   barometer's drift does not pass through that smoothing.
//! - `accel_gps`, at each new GPS fix: the specific force's magnitude the accelerometer measured,
//!   integrated over the interval between the fixes (shifted by the GPS lag), less the one the
//!   change of the fixes' velocity gives, `|dv / dt - g| dt`, summed from fix to fix with a leak
//!   of 3 s: a velocity along the thrust, in m/s. A magnitude needs no attitude (an AHRS that
//!   levels itself in a gusty wind is degrees off) and no model of the thrust, so a motor, the
//!   wind and the vehicle's mass and drag leave it alone; an accelerometer bias `b` along the
//!   thrust adds `3 s * b` to it while it acts, and leaves it with the leak when it ends (a plain
//!   sum would keep a hard manoeuvre's error as a step forever: real SITL showed it).

use std::fmt;

use crate::output::{N_OUTPUTS, Output};

/// The sensor channels the detector can test (the observer's first 16 outputs).
pub const SENSOR_CHANNELS: usize = 16;
/// Residuals the detector can test.
pub const SIGNALS: usize = SENSOR_CHANNELS + 5;

/// One residual the detector tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Signal {
    /// The observer's residual of a sensor channel.
    Sensor(Output),
    /// A GPS fix's position step against its velocity, per NED axis (0, 1, 2).
    GpsStep(usize),
    /// Barometric altitude against GPS height.
    BaroGps,
    /// The accelerometer's specific force against the GPS velocity's change.
    AccelGps,
}

impl Signal {
    /// Every residual, in the detector's order.
    pub const ALL: [Signal; SIGNALS] = {
        let mut all = [Signal::BaroGps; SIGNALS];
        let mut i = 0;
        while i < SENSOR_CHANNELS {
            all[i] = Signal::Sensor(Output::ALL[i]);
            i += 1;
        }
        all[SENSOR_CHANNELS] = Signal::GpsStep(0);
        all[SENSOR_CHANNELS + 1] = Signal::GpsStep(1);
        all[SENSOR_CHANNELS + 2] = Signal::GpsStep(2);
        all[SENSOR_CHANNELS + 3] = Signal::BaroGps;
        all[SENSOR_CHANNELS + 4] = Signal::AccelGps;
        all
    };

    /// Name, as the `[detection]` table writes it.
    pub const fn name(self) -> &'static str {
        match self {
            Signal::Sensor(output) => output.name(),
            Signal::GpsStep(0) => "gps_step_n",
            Signal::GpsStep(1) => "gps_step_e",
            Signal::GpsStep(_) => "gps_step_d",
            Signal::BaroGps => "baro_gps",
            Signal::AccelGps => "accel_gps",
        }
    }

    /// Its position in [`Signal::ALL`], as an alarm event's `signal` says it
    /// ([`wire::SIGNAL_NAMES`]).
    pub fn index(self) -> u32 {
        Signal::ALL
            .iter()
            .position(|s| *s == self)
            .expect("every signal") as u32
    }

    /// The residual of that name.
    pub fn named(name: &str) -> Option<Signal> {
        Signal::ALL.into_iter().find(|r| r.name() == name)
    }

    /// Whether it can be evaluated when the observer measures `measured`.
    pub fn available(self, measured: &[Output]) -> bool {
        let has = |o: Output| measured.contains(&o);
        match self {
            Signal::Sensor(output) => has(output),
            Signal::GpsStep(axis) => {
                has(Output::ALL[axis]) && has(Output::ALL[Output::GpsVn.index() + axis])
            }
            Signal::BaroGps => has(Output::BaroAlt) && has(Output::GpsD),
            Signal::AccelGps => {
                [Output::AccelX, Output::AccelY, Output::AccelZ]
                    .into_iter()
                    .all(has)
                    && [Output::GpsVn, Output::GpsVe, Output::GpsVd]
                        .into_iter()
                        .all(has)
            }
        }
    }
}

impl fmt::Display for Signal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Longest interval between two fixes the GPS step is taken across, s.
const MAX_FIX_INTERVAL_S: f64 = 1.0;

/// The last GPS fix, for the step residual.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fix {
    time_us: u64,
    position: [f64; 3],
    velocity: [f64; 3],
}

/// Weight of a fix's position in the smoothed GPS height once it has settled: its time constant
/// is 20 fixes (4 s at 5 Hz), over which the integrated velocity's error (a few centimetres)
/// stays below a fix's.
const HEIGHT_GAIN: f64 = 0.05;
/// Fixes in a row refused by the smoothed height's gate after which it starts again from the
/// fixes (the GPS height itself moved).
const HEIGHT_REFUSALS: u32 = 5;

/// The GPS height the barometer is compared with: the down position carried from fix to fix by
/// the fixes' own down velocity and pulled toward each fix by [`HEIGHT_GAIN`] (the running mean
/// of the fixes' offsets from it until that weight is reached). It takes no fix that the GPS
/// step's test would flag, nor one off it by more than that test's threshold on the down axis,
/// and none while the caller says to coast (a GPS alarm stands): a glitch's jumped fixes never
/// move it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GpsHeight {
    /// The smoothed down position, m (NaN before the first fix).
    down: f64,
    /// Fixes taken since it started.
    taken: u32,
    /// Fixes refused in a row.
    refused: u32,
}

impl Default for GpsHeight {
    fn default() -> GpsHeight {
        GpsHeight {
            down: f64::NAN,
            taken: 0,
            refused: 0,
        }
    }
}

impl GpsHeight {
    /// Starts again from the fix at `down`.
    fn start(&mut self, down: f64) {
        (self.down, self.taken, self.refused) = (down, 1, 0);
    }

    /// Carries the height `dt` s at the down velocity `vd`, then takes the fix at `down` unless
    /// `refuse` (or refuses it for standing off by more than `gate`, m). Whether it started again
    /// from the fix.
    fn update(&mut self, down: f64, vd: f64, dt: f64, refuse: bool, gate: f64) -> bool {
        if self.down.is_nan() {
            self.start(down);
            return true;
        }
        let carried = self.down + vd * dt;
        let innovation = down - carried;
        if refuse || innovation.abs() > gate {
            self.down = carried;
            self.refused += 1;
            // refused fixes while nothing is flagged: the GPS height itself moved
            if !refuse && self.refused >= HEIGHT_REFUSALS {
                self.start(down);
                return true;
            }
            return false;
        }
        self.taken += 1;
        self.refused = 0;
        self.down = carried + innovation * HEIGHT_GAIN.max(f64::from(self.taken).recip());
        false
    }
}

/// Frames of the specific force's running integral kept, for the GPS lag (0.85 s at 1200 Hz).
const FORCE_FRAMES: usize = 1024;
/// Standard gravity, m/s^2: a velocity's change less it is what an accelerometer measures.
const GRAVITY: f64 = 9.80665;
/// Largest disagreement of the specific force with the GPS velocity's change that a fix's
/// interval adds to the velocity along the thrust, m/s^2: beyond half a g, it is the GPS
/// velocity that jumped (the accelerometer's own tests see a bias that large at once).
const MAX_FORCE_DISAGREEMENT: f64 = 5.0;
/// Weight by which the fixes' epochs follow the times the frames see the fixes: a fix seen
/// 40 ms late moves them by 4 ms.
const EPOCH_GAIN: f64 = 0.1;
/// Fixes over which the velocity along the thrust leaks back to 0 (3 s at 5 Hz).
const FORCE_LEAK_FIXES: f64 = 15.0;

/// The magnitude of the accelerometer's specific force integrated frame by frame, the last
/// [`FORCE_FRAMES`] values of the integral kept with their times.
#[derive(Debug, Clone)]
struct ForceIntegral {
    /// Per frame, its time (s) and the integral up to it (m/s), in a ring.
    ring: Box<[(f64, f64)]>,
    newest: usize,
    held: usize,
}

impl ForceIntegral {
    fn new() -> ForceIntegral {
        ForceIntegral {
            ring: vec![(0.0, 0.0); FORCE_FRAMES].into_boxed_slice(),
            newest: 0,
            held: 0,
        }
    }

    fn reset(&mut self) {
        self.held = 0;
    }

    /// Takes the frame at `time_s` with specific force `f` (m/s^2, body axes), which acted since
    /// the frame before.
    fn add(&mut self, time_s: f64, f: [f64; 3]) {
        let magnitude = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        if !magnitude.is_finite() {
            return;
        }
        let mut sum = 0.0;
        if self.held > 0 {
            let (last_s, last_sum) = self.ring[self.newest];
            if time_s <= last_s {
                return;
            }
            sum = last_sum + magnitude * (time_s - last_s);
            self.newest = (self.newest + 1) % FORCE_FRAMES;
        }
        self.ring[self.newest] = (time_s, sum);
        self.held = (self.held + 1).min(FORCE_FRAMES);
    }

    /// The integral at `time_s`, interpolated between the frames around it (none outside the
    /// frames held).
    fn at(&self, time_s: f64) -> Option<f64> {
        let mut later = self.ring[self.newest];
        if self.held == 0 || time_s > later.0 {
            return None;
        }
        for back in 1..self.held {
            let earlier = self.ring[(self.newest + FORCE_FRAMES - back) % FORCE_FRAMES];
            if earlier.0 <= time_s {
                let share = (time_s - earlier.0) / (later.0 - earlier.0);
                return Some(earlier.1 + share * (later.1 - earlier.1));
            }
            later = earlier;
        }
        None
    }
}

/// The structured residuals of one frame (NaN where the frame does not give them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParityValues {
    /// Whether the frame brought a new GPS fix.
    pub fix: bool,
    /// The GPS step per axis, at a new fix (NaN at the first fix, or one after a gap).
    pub gps_step: [f64; 3],
    /// The height disagreement, at a new fix.
    pub baro_gps: f64,
    /// The specific force's disagreement with the GPS velocity, at a new fix.
    pub accel_gps: f64,
    /// Whether the smoothed GPS height started again at this frame (from the fixes it refused,
    /// or at a fix after a gap): the barometer's disagreement then learns its baseline afresh.
    pub restarted: bool,
    /// That disagreement without the lag term, and the down velocity it was fitted on.
    pub baro_gps_unlagged: (f64, f64),
}

/// Intervals between fixes the fix period is the median of.
const PERIOD_INTERVALS: usize = 15;

/// The last intervals between fixes, s: their median is the GPS's fix period, whatever a few
/// fixes seen late or early (or missed) did.
#[derive(Debug, Clone, Copy, Default)]
struct FixIntervals {
    seen: [f64; PERIOD_INTERVALS],
    count: usize,
}

impl FixIntervals {
    fn add(&mut self, seen: f64) {
        self.seen[self.count % PERIOD_INTERVALS] = seen;
        self.count += 1;
    }

    /// The median of the intervals held (none before the first).
    fn period_s(&self) -> Option<f64> {
        let n = self.count.min(PERIOD_INTERVALS);
        let mut sorted = self.seen;
        let held = &mut sorted[..n];
        held.sort_unstable_by(f64::total_cmp);
        (n > 0).then(|| held[n / 2])
    }
}

/// Computes the structured residuals from each frame's measurement.
#[derive(Debug, Clone)]
pub struct Parity {
    gps_lag_s: f64,
    /// Per axis, the GPS step beyond which a fix is not taken into the smoothed height, m.
    step_gate: [f64; 3],
    last: Option<Fix>,
    /// The intervals between fixes, for the fix period.
    intervals: FixIntervals,
    height: GpsHeight,
    baro_sum: f64,
    baro_count: u32,
    force: ForceIntegral,
    /// The last fix's epoch as the frames' clock tells it, s.
    epoch_s: f64,
    /// The specific force's integral at the last fix's epoch less the GPS lag (NaN: not held).
    force_before: f64,
    /// The velocity along the thrust, leaky-summed over the fixes (`accel_gps`), m/s.
    along_thrust: f64,
}

impl Default for Parity {
    fn default() -> Parity {
        Parity::new(0.0, [f64::INFINITY; 3])
    }
}

impl Parity {
    /// The structured residuals of a GPS with lag `gps_lag_s`, whose smoothed height takes no fix
    /// that steps by more than `step_gate` (m, per axis: the GPS step test's thresholds).
    pub fn new(gps_lag_s: f64, step_gate: [f64; 3]) -> Parity {
        Parity {
            gps_lag_s,
            step_gate,
            last: None,
            intervals: FixIntervals::default(),
            height: GpsHeight::default(),
            baro_sum: 0.0,
            baro_count: 0,
            force: ForceIntegral::new(),
            epoch_s: f64::NAN,
            force_before: f64::NAN,
            along_thrust: 0.0,
        }
    }

    /// Forgets the last fix, the fix period, the smoothed height and the specific force.
    pub fn reset(&mut self) {
        self.last = None;
        self.intervals = FixIntervals::default();
        self.height = GpsHeight::default();
        (self.baro_sum, self.baro_count) = (0.0, 0);
        self.force.reset();
        (self.epoch_s, self.force_before, self.along_thrust) = (f64::NAN, f64::NAN, 0.0);
    }

    /// The structured residuals after the frame with measurement `y` (over all output channels,
    /// NaN where not measured); `coast`: the smoothed height takes no fix (a GPS alarm stands).
    pub fn update(&mut self, time_us: u64, y: &[f64; N_OUTPUTS], coast: bool) -> ParityValues {
        let baro = y[Output::BaroAlt.index()];
        let seen_s = time_us as f64 * 1e-6;
        let accel = Output::AccelX.index();
        self.force
            .add(seen_s, [y[accel], y[accel + 1], y[accel + 2]]);
        let mut values = ParityValues {
            fix: false,
            gps_step: [f64::NAN; 3],
            baro_gps: f64::NAN,
            accel_gps: f64::NAN,
            restarted: false,
            baro_gps_unlagged: (f64::NAN, f64::NAN),
        };
        let fix = Fix {
            time_us,
            position: [y[0], y[1], y[2]],
            velocity: [y[3], y[4], y[5]],
        };
        let fresh = match self.last {
            None => true,
            Some(last) => last.position != fix.position || last.velocity != fix.velocity,
        };
        if !fresh {
            self.baro_sum += baro;
            self.baro_count += 1;
            return values;
        }
        values.fix = true;
        let down = fix.position[2];
        match self.last {
            Some(last) => {
                let seen = time_us.saturating_sub(last.time_us) as f64 * 1e-6;
                let dt = self.fix_interval(seen);
                if dt > 0.0 && seen <= MAX_FIX_INTERVAL_S {
                    values.gps_step = std::array::from_fn(|i| {
                        fix.position[i]
                            - last.position[i]
                            - 0.5 * (fix.velocity[i] + last.velocity[i]) * dt
                    });
                    let vd = 0.5 * (fix.velocity[2] + last.velocity[2]);
                    let flagged = (0..3).any(|i| values.gps_step[i].abs() > self.step_gate[i]);
                    let before = self.height.down;
                    values.restarted =
                        self.height
                            .update(down, vd, dt, coast || flagged, self.step_gate[2]);
                    if self.baro_count > 0 && !values.restarted {
                        let baro_mean = self.baro_sum / f64::from(self.baro_count);
                        let d = 0.5 * (self.height.down + before);
                        values.baro_gps_unlagged = (baro_mean + d, vd);
                        values.baro_gps = baro_mean + d + self.gps_lag_s * vd;
                    }
                    let (before, epoch) = (self.epoch_s, self.epoch_s + dt);
                    self.epoch_s = epoch + EPOCH_GAIN * (seen_s - epoch);
                    values.accel_gps =
                        self.along_thrust(&fix, &last, dt, self.epoch_s - before, flagged);
                } else {
                    self.start_levels(down, seen_s);
                    values.restarted = true;
                }
            }
            None => {
                self.start_levels(down, seen_s);
                values.restarted = true;
            }
        }
        self.last = Some(fix);
        (self.baro_sum, self.baro_count) = (baro, 1);
        values
    }

    /// The smoothed height and the velocity along the thrust start again at a fix (of height
    /// `down`, seen at `seen_s`) with no interval before it.
    fn start_levels(&mut self, down: f64, seen_s: f64) {
        self.height.start(down);
        self.epoch_s = seen_s;
        self.force_before = self.force.at(seen_s - self.gps_lag_s).unwrap_or(f64::NAN);
        self.along_thrust = 0.0;
    }

    /// The velocity along the thrust after the fix `fix`, `dt` s of fix epochs after `last`
    /// (the epoch already advanced, by `span_s`): the last one, leaked by one fix's share of
    /// [`FORCE_LEAK_FIXES`], plus the accelerometer's specific force integrated between the two
    /// epochs less the GPS lag, less the one the velocity's change gives over as long (NaN while
    /// the frames do not reach back so far). A fix whose step the GPS step test
    /// would flag (`flagged`), or whose velocity changed by more than the force allows
    /// ([`MAX_FORCE_DISAGREEMENT`]), adds nothing: its velocity is in doubt, not the force.
    fn along_thrust(&mut self, fix: &Fix, last: &Fix, dt: f64, span_s: f64, flagged: bool) -> f64 {
        let Some(now) = self.force.at(self.epoch_s - self.gps_lag_s) else {
            self.force_before = f64::NAN;
            return f64::NAN;
        };
        let before = std::mem::replace(&mut self.force_before, now);
        if before.is_nan() {
            return f64::NAN;
        }
        let a: [f64; 3] = std::array::from_fn(|i| (fix.velocity[i] - last.velocity[i]) / dt);
        let gps = (a[0] * a[0] + a[1] * a[1] + (GRAVITY - a[2]).powi(2)).sqrt();
        let disagreement = now - before - gps * span_s;
        self.along_thrust *= 1.0 - FORCE_LEAK_FIXES.recip();
        if !flagged && disagreement.abs() <= MAX_FORCE_DISAGREEMENT * span_s {
            self.along_thrust += disagreement;
        }
        self.along_thrust
    }

    /// The time between two fixes the frames saw `seen` s apart. A receiver fixes at exact
    /// epochs, but the frames see each fix when the autopilot's GPS driver has read it, tens of
    /// milliseconds late or early at times (ArduPilot SITL: 0.241 s, then 0.159 s, for a 5 Hz
    /// GPS), and 40 ms at 5 m/s is a 0.2 m step: the interval is taken as the whole number of
    /// fix periods nearest to it, the period the median of the last intervals.
    fn fix_interval(&mut self, seen: f64) -> f64 {
        self.intervals.add(seen);
        match self.intervals.period_s() {
            Some(period) if period > 0.0 => (seen / period).round().max(1.0) * period,
            _ => seen,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_availability_follows_the_measured_channels() {
        for r in Signal::ALL {
            assert_eq!(Signal::named(r.name()), Some(r));
            // the C side names a residual by its index in the wire's list
            assert_eq!(wire::SIGNAL_NAMES[r.index() as usize], r.name());
        }
        for (i, test) in crate::detection::detector::TESTS.iter().enumerate() {
            assert_eq!(wire::AlarmTest::ALL[i + 1].name(), *test);
        }
        assert_eq!(Signal::named("n"), None);
        assert!(Signal::BaroGps.available(Output::SENSORS));
        assert!(!Signal::BaroGps.available(&[Output::BaroAlt]));
        assert!(Signal::GpsStep(2).available(&[Output::GpsD, Output::GpsVd]));
        assert!(!Signal::GpsStep(2).available(&[Output::GpsD, Output::GpsVn]));
    }

    #[test]
    fn the_gps_step_is_zero_for_a_consistent_track_and_a_glitch_on_its_first_fix() {
        // constant acceleration: the trapezoid is exact
        let (a, v0) = ([0.4, -0.2, 0.0], [3.0, 1.0, 0.0]);
        let y_at = |t: f64, glitch: f64| {
            let mut y = [f64::NAN; N_OUTPUTS];
            for i in 0..3 {
                y[i] = v0[i] * t + 0.5 * a[i] * t * t + if i == 0 { glitch } else { 0.0 };
                y[3 + i] = v0[i] + a[i] * t;
            }
            y[Output::BaroAlt.index()] = -y[2] + 0.3;
            y
        };
        let mut parity = Parity::default();
        let first = parity.update(0, &y_at(0.0, 0.0), false);
        assert!(
            first.gps_step.iter().all(|s| s.is_nan()),
            "no step at the first fix"
        );
        assert!(first.baro_gps.is_nan());
        let step = parity.update(200_000, &y_at(0.2, 0.0), false).gps_step;
        assert!(step.iter().all(|s| s.abs() < 1e-12), "{step:?}");
        // a held fix is no new fix
        let held = parity.update(201_000, &y_at(0.2, 0.0), false);
        assert!(held.gps_step.iter().all(|s| s.is_nan()));
        let glitch = parity.update(400_000, &y_at(0.4, 5.0), false);
        assert!(
            (glitch.gps_step[0] - 5.0).abs() < 1e-9 && glitch.gps_step[1].abs() < 1e-9,
            "{glitch:?}"
        );
        // the barometer reads 0.3 m above the GPS height, held over the fix interval
        assert!((glitch.baro_gps - 0.3).abs() < 1e-9, "{}", glitch.baro_gps);
    }

    /// Fixes of a vehicle climbing at 1 m/s, every 0.2 s for `seconds`, each fix's position off
    /// by uniform noise of +-0.3 m (the simulator's) plus `glitch(t)` down, its velocity exact,
    /// and the barometer reading the true height plus `drift(t)`; the height disagreement of
    /// each fix, with whether the smoothed height started again, `coast(t)` said to coast.
    fn heights(
        seconds: f64,
        glitch: impl Fn(f64) -> f64,
        drift: impl Fn(f64) -> f64,
        coast: impl Fn(f64) -> bool,
    ) -> Vec<(f64, f64, bool)> {
        let mut parity = Parity::new(0.0, [1.0; 3]);
        let mut state = 12345u64;
        let mut noise = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.6
        };
        let mut out = Vec::new();
        for epoch in 0..(seconds * 5.0) as u64 {
            let t = epoch as f64 * 0.2;
            let mut y = [f64::NAN; N_OUTPUTS];
            y[..6].copy_from_slice(&[noise(), noise(), -t + noise() + glitch(t), 0.0, 0.0, -1.0]);
            // this frame's barometer is the next interval's one sample: the height at its middle
            y[Output::BaroAlt.index()] = t + 0.1 + drift(t);
            let v = parity.update(epoch * 200_000, &y, coast(t));
            out.push((t, v.baro_gps, v.restarted));
        }
        out
    }

    /// The sample standard deviation of the finite values.
    fn spread(values: impl Iterator<Item = f64>) -> f64 {
        let v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    }

    #[test]
    fn the_gps_height_is_smoothed_by_its_velocity_and_the_barometers_drift_is_not() {
        let quiet = heights(120.0, |_| 0.0, |_| 0.0, |_| false);
        // a mean of two fixes has a sigma of 0.3 / sqrt(6) = 0.12 m; 20 fixes' weight, a third
        let settled = spread(quiet.iter().filter(|h| h.0 > 10.0).map(|h| h.1));
        assert!(settled < 0.045, "{settled} m");
        assert_eq!(
            quiet.iter().filter(|h| h.2).count(),
            1,
            "started at the first fix only"
        );
        // a drift of 0.1 m/s from 60 s: all of it in the disagreement, at once (its sample
        // is the last fix's frame's)
        let drifting = heights(120.0, |_| 0.0, |t| 0.1 * (t - 60.0).max(0.0), |_| false);
        for ((t, q, _), (_, d, _)) in quiet.iter().zip(&drifting).filter(|h| h.0.0 > 60.5) {
            let expected = 0.1 * (t - 0.2 - 60.0);
            assert!((d - q - expected).abs() < 1e-9, "at {t} s: {} m", d - q);
        }
    }

    #[test]
    fn a_glitch_of_the_gps_height_never_moves_the_smoothed_height() {
        let quiet = heights(60.0, |_| 0.0, |_| 0.0, |_| false);
        let jumped = |t: f64| if (30.0..40.0).contains(&t) { 3.0 } else { 0.0 };
        // coasting while the alarm stands (from the glitch's first fix, as the detector raises
        // it, to 1 s after its end)
        let held = heights(60.0, jumped, |_| 0.0, |t| (30.2..41.0).contains(&t));
        for ((t, q, _), (_, h, restarted)) in quiet.iter().zip(&held).skip(1) {
            assert!(!restarted, "restarted at {t} s");
            // the height carried by the exact velocity: the fixes' weight left unmoved
            assert!((q - h).abs() < 0.1, "at {t} s: {h} against {q}");
        }
        // with no alarm, a height that stays off starts again after five refused fixes
        let unheld = heights(60.0, jumped, |_| 0.0, |_| false);
        let restarts: Vec<u64> = unheld
            .iter()
            .filter(|h| h.2)
            .map(|h| (h.0 * 5.0).round() as u64)
            .collect();
        // the fixes at 30.0 and 40.0 s step (flagged), the next four stand off
        assert_eq!(restarts, [0, 154, 204], "fix epochs: {restarts:?}");
    }

    /// The velocity along the thrust at each fix of a vehicle on a track that speeds up, slows
    /// down, climbs and sinks, framed at 1200 Hz and fixed at 5 Hz with a lag of 0.2 s (the
    /// parity told `lag_s`), its accelerometer reading the specific force in body axes that turn
    /// about the vertical and tilt, plus `bias(t)` along the thrust; every fifth fix seen `late`
    /// us after its epoch.
    fn along_thrust(lag_s: f64, late: u64, bias: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
        let (mean, swing, omega) = ([3.0, -2.0, -0.8], [4.0, 3.0, 2.5], [0.21, 0.13, 0.9]);
        let velocity = |t: f64| -> [f64; 3] {
            std::array::from_fn(|i| mean[i] + swing[i] * omega[i] * (omega[i] * t).cos())
        };
        let position = |t: f64| -> [f64; 3] {
            std::array::from_fn(|i| mean[i] * t + swing[i] * (omega[i] * t).sin())
        };
        let acceleration = |t: f64| -> [f64; 3] {
            std::array::from_fn(|i| -swing[i] * omega[i] * omega[i] * (omega[i] * t).sin())
        };
        let mut parity = Parity::new(lag_s, [f64::INFINITY; 3]);
        let mut out = Vec::new();
        let mut y = [f64::NAN; N_OUTPUTS];
        for frame in 0..72_000u64 {
            let t = frame as f64 / 1200.0;
            if frame % 240 == 0 {
                let fixed = t - 0.2;
                y[..3].copy_from_slice(&position(fixed));
                y[3..6].copy_from_slice(&velocity(fixed));
            }
            let a = acceleration(t);
            let f = [a[0], a[1], a[2] - GRAVITY];
            let magnitude = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
            let scale = 1.0 + bias(t) / magnitude;
            // body axes: turned by a yaw of 0.5 rad/s about the vertical, the force unchanged
            let (sin, cos) = (0.5 * t).sin_cos();
            let accel = Output::AccelX.index();
            y[accel] = scale * (cos * f[0] + sin * f[1]);
            y[accel + 1] = scale * (-sin * f[0] + cos * f[1]);
            y[accel + 2] = scale * f[2];
            y[Output::BaroAlt.index()] = -y[2];
            let seen = if frame % 1200 == 480 { late } else { 0 };
            let time_us = frame * 1_000_000 / 1200 + seen;
            let v = parity.update(time_us, &y, false);
            if v.accel_gps.is_finite() {
                out.push((t, v.accel_gps));
            }
        }
        out
    }

    #[test]
    fn the_specific_force_agrees_with_the_gps_velocity_whatever_the_attitude() {
        let level = |track: &[(f64, f64)], from: f64| -> (f64, f64) {
            let after: Vec<f64> = track.iter().filter(|p| p.0 >= from).map(|p| p.1).collect();
            let (lo, hi) = after
                .iter()
                .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
            (lo, hi)
        };
        let quiet = along_thrust(0.2, 0, |_| 0.0);
        assert!(quiet.len() > 280, "{} fixes", quiet.len());
        let (lo, hi) = level(&quiet, 0.0);
        // the rectangle rule's error over a minute of 1200 Hz frames
        assert!(hi - lo < 0.01, "{lo} to {hi} m/s");
        // without the lag, the force is integrated 0.2 s away from the velocity
        let (lo, hi) = level(&along_thrust(0.0, 0, |_| 0.0), 0.0);
        assert!(hi - lo > 0.2, "{lo} to {hi} m/s");
        // fixes seen 40 ms late once a second move it by the force over the epochs' shift
        let (lo, hi) = level(&along_thrust(0.2, 40_000, |_| 0.0), 0.0);
        assert!(hi - lo < 0.1, "{lo} to {hi} m/s");
        // a bias of 0.1 m/s^2 along the thrust from 30 to 45 s: its integral over each fix's
        // interval (the epochs 0.2 s before the frames), summed with the leak
        let acting = |t: f64| (30.0..45.0).contains(&t);
        let biased = along_thrust(0.2, 0, |t| if acting(t) { 0.1 } else { 0.0 });
        let mut expected = 0.0;
        let mut largest = 0.0f64;
        for ((t, q), (_, b)) in quiet.iter().zip(&biased) {
            let overlap = (t - 0.2).min(45.0) - (t - 0.4).max(30.0);
            expected = expected * (1.0 - FORCE_LEAK_FIXES.recip()) + 0.1 * overlap.max(0.0);
            assert!((b - q - expected).abs() < 0.005, "at {t} s: {} m/s", b - q);
            largest = largest.max(b - q);
        }
        // a bias held for five leaks' time stands at the leak's time times the bias
        assert!((largest - 0.1 * 3.0).abs() < 0.01, "{largest} m/s");
    }

    #[test]
    fn fixes_seen_late_or_early_are_stepped_across_their_epochs() {
        // a track at 5 m/s north, fixed every 0.2 s; the frames see every fifth fix 40 ms late
        // (as in SITL: 0.241 s, then 0.159 s)
        let y_at = |epoch: u64| {
            let mut y = [f64::NAN; N_OUTPUTS];
            let t = epoch as f64 * 0.2;
            y[..6].copy_from_slice(&[5.0 * t, 0.0, -10.0, 5.0, 0.0, 0.0]);
            y[Output::BaroAlt.index()] = 10.0;
            y
        };
        let mut parity = Parity::default();
        let mut worst = 0.0f64;
        for epoch in 0..60 {
            let jitter = if epoch % 5 == 3 { 40_000 } else { 0 };
            let seen_us = (epoch * 200_000) as i64 + jitter;
            let step = parity.update(seen_us as u64, &y_at(epoch), false).gps_step[0];
            if epoch > 1 {
                worst = worst.max(step.abs());
            }
        }
        // 40 ms late is 0.2 m at 5 m/s
        assert!(worst < 1e-9, "a step of {worst} m from the jitter alone");
        // a missed fix is two epochs
        let across = parity.update(62 * 200_000, &y_at(62), false).gps_step[0];
        assert!(across.abs() < 1e-9, "{across}");
    }
}
