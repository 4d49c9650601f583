//! Holding a GPS alarm while a glitch stands. The observer follows a GPS that has jumped (it is
//! the only horizontal position sensor), so its residuals are back within their noise a second
//! after the jump, and the alarm would clear while the glitch still stands. The hold compares
//! each fix with a position that does not take the jumped fixes: the last fix trusted before the
//! alarm, carried forward by the fixes' own velocity (the sum of the GPS steps of
//! [`super::signal`] since then). This is how EKF3 rides out a glitch: it rejects the position
//! and keeps fusing the velocity, which a receiver measures from the carriers' Doppler shift, not
//! from its positions, and which SITL's glitch leaves alone.
//!
//! The sum's error is the noise of two fixes (the trusted one and the last), a GPS step's sigma,
//! plus the velocity's noise integrated, a random walk of centimetres per minute in the
//! simulator. A real receiver's position wanders against its velocity by about a metre over
//! minutes, so the hold lasts at most [`MAX_HOLD_S`]. The steps' sigma alone does not tell a
//! glitch's end from that wander: ArduPilot SITL's GPS steps have a sigma of 4-8 mm, and after a
//! glitch of 11 m the carried position stood 4-5 sigmas off now and then for as long as it was
//! carried. So a glitch also stands only while the fixes stay at least [`HOLD_SHARE`] of its
//! largest offset away: between the glitch's offset and none, the nearer one is taken.

/// How far, in GPS steps' sigmas (the norm over the three axes), a fix must stay from the
/// carried position for the alarm to stand.
pub const HOLD_SIGMAS: f64 = 4.0;

/// Share of the largest offset since the trusted fix that the fixes must stay off the carried
/// position for the alarm to stand.
pub const HOLD_SHARE: f64 = 0.5;

/// Least distance, m, the fixes must stay off the carried position for the alarm to stand: a
/// receiver's position wanders against its velocity by about a metre over minutes, so a nearer
/// offset does not tell a glitch from that wander. (On a receiver as quiet as ArduPilot SITL's,
/// whose steps' sigma is millimetres, the sigmas alone held alarms that no glitch raised, a
/// baro drift's say, for a minute.)
pub const HOLD_FLOOR_M: f64 = 1.0;

/// Longest a GPS alarm is held against the carried position, s.
pub const MAX_HOLD_S: f64 = 60.0;

/// The position carried from the last trusted fix by the fixes' velocity, as an offset of the
/// fixes from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlitchHold {
    /// 1 / the GPS step's sigma per axis (none: the hold is off, the steps are not tested).
    inverse_sigma: Option<[f64; 3]>,
    /// The last fixes' summed steps since the last trusted fix, m.
    offset: [f64; 3],
    /// Whether every fix since the trusted one gave its step (none was missed).
    unbroken: bool,
    /// The time of the last trusted fix, us.
    trusted_us: u64,
    /// The largest squared offset since the trusted fix, in sigmas.
    peak_z2: f64,
}

impl GlitchHold {
    /// A hold for GPS steps of sigmas `sigma` per axis (none: no hold).
    pub fn new(sigma: Option<[f64; 3]>) -> GlitchHold {
        GlitchHold {
            inverse_sigma: sigma.map(|s| s.map(f64::recip)),
            offset: [0.0; 3],
            unbroken: false,
            trusted_us: 0,
            peak_z2: 0.0,
        }
    }

    /// Takes a frame's GPS steps (`fix`: whether the frame brought a new fix; NaN steps at a
    /// fix: the step could not be taken, the carried position is lost).
    pub fn take(&mut self, fix: bool, step: [f64; 3]) {
        if !fix {
            return;
        }
        if step.iter().all(|s| s.is_finite()) {
            (0..3).for_each(|i| self.offset[i] += step[i]);
            self.peak_z2 = self.peak_z2.max(self.z2());
        } else {
            self.unbroken = false;
        }
    }

    /// Trusts the frame's fix (no alarm stands after it): the carried position starts from it.
    pub fn trust(&mut self, fix: bool, time_us: u64) {
        if fix {
            self.offset = [0.0; 3];
            self.unbroken = true;
            self.trusted_us = time_us;
            self.peak_z2 = 0.0;
        }
    }

    /// Forgets the carried position (the tests start again, or frames were lost).
    pub fn reset(&mut self) {
        self.offset = [0.0; 3];
        self.unbroken = false;
        self.peak_z2 = 0.0;
    }

    /// The carried position's squared offset from the fixes, in sigmas (0 without sigmas).
    fn z2(&self) -> f64 {
        self.inverse_sigma.map_or(0.0, |inverse| {
            (0..3).map(|i| (self.offset[i] * inverse[i]).powi(2)).sum()
        })
    }

    /// Whether the fixes at `time_us` stand off the carried position: a glitch still stands.
    pub fn holds(&self, time_us: u64) -> bool {
        if self.inverse_sigma.is_none() {
            return false;
        }
        let fresh = time_us.saturating_sub(self.trusted_us) as f64 * 1e-6 <= MAX_HOLD_S;
        let least = HOLD_SIGMAS.max(HOLD_SHARE * self.peak_z2.sqrt());
        let metres: f64 = self.offset.iter().map(|o| o * o).sum::<f64>().sqrt();
        self.unbroken && fresh && self.z2() > least * least && metres > HOLD_FLOOR_M
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detection::signal::Parity;
    use crate::output::N_OUTPUTS;

    /// A receiver's errors: uniform noise of +-`position` m and +-`velocity` m/s, and a wander of
    /// its position that its velocity does not see, `wander` m of amplitude over 20 s.
    struct Receiver {
        position: f64,
        velocity: f64,
        wander: f64,
        /// The sigma of its GPS steps, m.
        sigma: f64,
    }

    /// The built-in simulator's GPS.
    const SIMULATOR: Receiver = Receiver {
        position: 0.3,
        velocity: 0.05,
        wander: 0.0,
        sigma: 0.245,
    };

    /// A GPS as ArduPilot SITL's: millimetres of noise, and a position that wanders by
    /// centimetres against the velocity, 4 sigmas of a step.
    const SITL: Receiver = Receiver {
        position: 0.01,
        velocity: 0.005,
        wander: 0.03,
        sigma: 0.007,
    };

    /// Fixes at 5 Hz of a vehicle circling at 6 m/s, from `receiver`, glitched by `glitch` m
    /// north from `from` s to `to` s, from the seed.
    fn fixes_of(
        receiver: &Receiver,
        seconds: f64,
        glitch: f64,
        (from, to): (f64, f64),
    ) -> Vec<(u64, [f64; N_OUTPUTS])> {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut uniform = move |half: f64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            half * (2.0 * (state >> 11) as f64 / (1u64 << 53) as f64 - 1.0)
        };
        let (radius, omega) = (30.0, 0.2);
        (0..(seconds * 5.0) as u64)
            .map(|k| {
                let t = k as f64 * 0.2;
                let (s, c) = (omega * t).sin_cos();
                let mut y = [f64::NAN; N_OUTPUTS];
                let offset = if (from..to).contains(&t) { glitch } else { 0.0 };
                let wander = receiver.wander * (0.3 * t).sin();
                let (p, v) = (receiver.position, receiver.velocity);
                y[0] = radius * c + offset + wander + uniform(p);
                y[1] = radius * s + uniform(p);
                y[2] = -10.0 + uniform(p);
                y[3] = -radius * omega * s + uniform(v);
                y[4] = radius * omega * c + uniform(v);
                y[5] = uniform(v);
                (k * 200_000, y)
            })
            .collect()
    }

    /// The simulator's fixes.
    fn fixes(seconds: f64, glitch: f64, window: (f64, f64)) -> Vec<(u64, [f64; N_OUTPUTS])> {
        fixes_of(&SIMULATOR, seconds, glitch, window)
    }

    /// The times a hold for the simulator's GPS steps held, trusting every fix before
    /// `alarm_s`.
    fn held(fixes: &[(u64, [f64; N_OUTPUTS])], alarm_s: f64) -> Vec<f64> {
        held_for(&SIMULATOR, fixes, alarm_s)
    }

    /// The times a hold for `receiver`'s GPS steps held, trusting every fix before `alarm_s`.
    fn held_for(receiver: &Receiver, fixes: &[(u64, [f64; N_OUTPUTS])], alarm_s: f64) -> Vec<f64> {
        let sigma = Some([receiver.sigma; 3]);
        let (mut parity, mut hold) = (Parity::default(), GlitchHold::new(sigma));
        let mut held = Vec::new();
        for &(time_us, ref y) in fixes {
            let values = parity.update(time_us, y, false);
            hold.take(values.fix, values.gps_step);
            let t = time_us as f64 * 1e-6;
            if t < alarm_s {
                hold.trust(values.fix, time_us);
            } else if hold.holds(time_us) {
                held.push(t);
            }
        }
        held
    }

    #[test]
    fn a_glitch_is_held_while_it_stands_and_no_longer() {
        let track = fixes(120.0, 5.0, (30.0, 40.0));
        let times = held(&track, 30.0);
        // every fix of the glitch holds, none after it
        assert_eq!(times.len(), 50, "{times:?}");
        assert!(times.iter().all(|t| (30.0..40.0).contains(t)), "{times:?}");
        // a glitch of the fixes' noise's size is not held
        assert!(held(&fixes(60.0, 0.3, (30.0, 40.0)), 30.0).is_empty());
    }

    #[test]
    fn a_glitch_far_larger_than_the_steps_noise_ends_when_the_fixes_come_back() {
        // a receiver whose position wanders by 4 sigmas of its steps: the glitch of 11 m is
        // held while it stands, and not after it, however the wander goes
        let track = fixes_of(&SITL, 120.0, 11.0, (30.0, 40.0));
        let times = held_for(&SITL, &track, 30.0);
        assert_eq!(times.len(), 50, "{times:?}");
        assert!(times.iter().all(|t| (30.0..40.0).contains(t)), "{times:?}");
    }

    #[test]
    fn a_quiet_receivers_wander_holds_no_alarm_that_no_glitch_raised() {
        // an alarm of another cause while the GPS is fine: its wander of 4 sigmas is no glitch
        let track = fixes_of(&SITL, 100.0, 0.0, (0.0, 0.0));
        assert!(held_for(&SITL, &track, 30.0).is_empty());
    }

    #[test]
    fn the_carried_position_stays_within_the_noise_for_its_longest_hold() {
        // no glitch, nothing trusted after 10 s: the carried position must not drift to a hold
        // for MAX_HOLD_S
        let track = fixes(10.0 + MAX_HOLD_S, 0.0, (0.0, 0.0));
        assert!(held(&track, 10.0).is_empty());
        // and a glitch that outlasts it is held for MAX_HOLD_S
        let track = fixes(100.0, 20.0, (10.0, 100.0));
        let times = held(&track, 10.0);
        let last = times.last().copied().unwrap_or(0.0);
        assert!((last - (10.0 + MAX_HOLD_S)).abs() < 0.3, "{last}");
    }

    #[test]
    fn a_missed_fix_ends_the_hold() {
        let mut track = fixes(60.0, 5.0, (30.0, 50.0));
        // 2 s without a fix at 35 s: the step across is not taken
        track.retain(|&(t, _)| !(35_000_000..37_000_000).contains(&t));
        let times = held(&track, 30.0);
        assert!(
            !times.is_empty() && times.iter().all(|&t| t < 35.0),
            "{times:?}"
        );
        // a hold without the steps' sigmas holds nothing
        let mut off = GlitchHold::new(None);
        off.trust(true, 0);
        off.take(true, [50.0, 0.0, 0.0]);
        assert!(!off.holds(200_000));
    }
}
