//! The change-detection tests each fault's shape calls for, on a normalised residual
//! `z = (r - mean) / sigma` (unit variance and zero mean in fault-free flight), one sample per
//! frame, no allocation:
//!
//! - [`Cusum`]: Page's two-sided cumulative sum (E. S. Page, "Continuous inspection schemes",
//!   Biometrika 41, 1954), `g+ = max(0, g+ + z - k)`, `g- = max(0, g- - z - k)`, alarm when either
//!   passes `h`. It is the optimal test for a shift of the mean by `2k` (Lorden 1971), so it
//!   catches a bias or a drift that the observer otherwise follows, leaving only a small offset.
//! - [`Jump`]: a large `|z|` held for a few frames, for a step (a GPS glitch): a shift far beyond
//!   the CUSUM's design shift is seen within a frame or two.
//! - [`Variance`]: an exponentially weighted variance of `z` against its fault-free level 1, the
//!   generalised likelihood ratio's statistic for a change of variance (M. Basseville and
//!   I. V. Nikiforov, "Detection of Abrupt Changes", 1993, section 2.2), for added noise (gyro
//!   noise).
//!
//! Each test's `update` returns whether it stands in alarm after the sample; each clears with
//! hysteresis (its statistic back below a fraction of the threshold), so an alarm does not
//! chatter at its edge.

/// Share of a threshold under which a raised alarm clears.
pub const CLEAR_SHARE: f64 = 0.5;

/// An exponential mean fed zeros decays through the subnormal numbers, where every operation
/// takes a hundred cycles (a held sensor does it): below this it is taken as zero.
const SETTLED: f64 = 1e-200;

/// `x`, or 0 when it is negligibly small.
pub fn settled(x: f64) -> f64 {
    if x.abs() < SETTLED { 0.0 } else { x }
}

/// Page's two-sided CUSUM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cusum {
    /// Allowance: half the mean shift (in sigmas) the test is tuned to.
    pub k: f64,
    /// Threshold on the cumulative sum.
    pub h: f64,
    up: f64,
    down: f64,
    alarm: bool,
}

impl Cusum {
    /// A test for a mean shift of `2 k` sigmas with threshold `h`.
    pub fn new(k: f64, h: f64) -> Cusum {
        Cusum {
            k,
            h,
            up: 0.0,
            down: 0.0,
            alarm: false,
        }
    }

    /// Takes one sample; whether the test stands in alarm.
    pub fn update(&mut self, z: f64) -> bool {
        self.up = (self.up + z - self.k).max(0.0);
        self.down = (self.down - z - self.k).max(0.0);
        let g = self.statistic();
        self.alarm = if self.alarm {
            g > CLEAR_SHARE * self.h
        } else {
            g > self.h
        };
        self.alarm
    }

    /// The larger of the two sums.
    pub fn statistic(&self) -> f64 {
        self.up.max(self.down)
    }

    /// Forgets the past (a re-initialised observer).
    pub fn reset(&mut self) {
        (self.up, self.down, self.alarm) = (0.0, 0.0, false);
    }
}

/// A step test: `|z|` above `threshold` for `persistence` frames in a row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jump {
    /// Threshold on `|z|`, sigmas.
    pub threshold: f64,
    /// Frames in a row above it that raise the alarm.
    pub persistence: u32,
    /// Frames in a row below half the threshold that clear it.
    pub release: u32,
    above: u32,
    below: u32,
    alarm: bool,
}

impl Jump {
    /// A step test.
    pub fn new(threshold: f64, persistence: u32, release: u32) -> Jump {
        Jump {
            threshold,
            persistence: persistence.max(1),
            release: release.max(1),
            above: 0,
            below: 0,
            alarm: false,
        }
    }

    /// Takes one sample; whether the test stands in alarm.
    pub fn update(&mut self, z: f64) -> bool {
        let size = z.abs();
        if size > self.threshold {
            (self.above, self.below) = (self.above.saturating_add(1), 0);
        } else if size < CLEAR_SHARE * self.threshold {
            (self.above, self.below) = (0, self.below.saturating_add(1));
        } else {
            self.above = 0;
        }
        if self.above >= self.persistence {
            self.alarm = true;
        } else if self.below >= self.release {
            self.alarm = false;
        }
        self.alarm
    }

    /// Forgets the past.
    pub fn reset(&mut self) {
        (self.above, self.below, self.alarm) = (0, 0, false);
    }
}

/// The fewest samples of its sensor a variance window must hold for the test to run (a window
/// of one sample has no spread).
pub const MIN_SAMPLES: f64 = 4.0;

/// An exponentially weighted variance of `z` about its own weighted mean, against a threshold
/// above its fault-free level 1: added noise raises it, a drift or a ramp (whose steps have a
/// mean but no spread) does not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variance {
    /// Weight of each new sample (1 / the window in frames).
    pub weight: f64,
    /// Threshold on the variance ratio.
    pub threshold: f64,
    mean: f64,
    square: f64,
    alarm: bool,
}

impl Variance {
    /// A variance test over about `window` frames.
    pub fn new(window: f64, threshold: f64) -> Variance {
        Variance {
            weight: 1.0 / window.max(1.0),
            threshold,
            mean: 0.0,
            square: 1.0,
            alarm: false,
        }
    }

    /// Takes one sample, one frame after the last; whether the test stands in alarm.
    pub fn update(&mut self, z: f64) -> bool {
        self.update_spanning(z, 1)
    }

    /// Takes one sample `frames` frames after the last (a sensor read more slowly than the
    /// frames): it weighs as much as the frames it spans, so that the window keeps its length in
    /// time. A sample that spans more than a [`MIN_SAMPLES`]th of the window starts the test
    /// afresh, in no alarm: a sensor read that slowly (a GPS) shows the window no noise.
    pub fn update_spanning(&mut self, z: f64, frames: u32) -> bool {
        let weight = self.weight * f64::from(frames);
        if weight > MIN_SAMPLES.recip() {
            self.reset();
            return false;
        }
        self.mean = settled(self.mean + weight * (z - self.mean));
        self.square = settled(self.square + weight * (z * z - self.square));
        let clear = 1.0 + CLEAR_SHARE * (self.threshold - 1.0);
        let v = self.statistic();
        self.alarm = if self.alarm {
            v > clear
        } else {
            v > self.threshold
        };
        self.alarm
    }

    /// The current variance ratio.
    pub fn statistic(&self) -> f64 {
        self.square - self.mean * self.mean
    }

    /// Whether the test stood in alarm after its last sample.
    pub fn standing(&self) -> bool {
        self.alarm
    }

    /// Forgets the past.
    pub fn reset(&mut self) {
        (self.mean, self.square, self.alarm) = (0.0, 1.0, false);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic standard normal samples (xorshift and Box-Muller), so the tests never flake.
    fn normals(seed: u64, n: usize) -> Vec<f64> {
        // spread the seed's bits first: xorshift's first outputs from a small state are small
        let mut s = (seed.wrapping_add(1)).wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let mut uniform = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let (u1, u2) = (uniform(), uniform());
                (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            })
            .collect()
    }

    /// Frames from the start of a fault to the first alarm, or None.
    fn delay(
        mut test: impl FnMut(f64) -> bool,
        noise: &[f64],
        fault: impl Fn(usize) -> f64,
    ) -> Option<usize> {
        (0..noise.len()).find(|&k| test(noise[k] + fault(k)))
    }

    #[test]
    fn cusum_holds_on_noise_and_finds_a_one_sigma_shift() {
        let noise = normals(3, 200_000);
        let mut quiet = Cusum::new(0.5, 8.0);
        let mut was = false;
        let raised = noise
            .iter()
            .filter(|z| {
                let now = quiet.update(**z);
                let rose = now && !was;
                was = now;
                rose
            })
            .count();
        // Siegmund's approximation of the in-control run length at k = 0.5, h = 8:
        // (exp(2 k h') - 2 k h' - 1) / (2 k^2) with h' = h + 1.166, about 19 000 frames per side,
        // so about 21 raises in 200 000 frames of noise
        assert!((8..50).contains(&raised), "{raised} alarms raised");
        let mut test = Cusum::new(0.5, 8.0);
        let found = delay(|z| test.update(z), &noise[..2000], |_| 1.0).expect("found");
        // the expected delay for a 1-sigma shift at h = 8 is about h / (1 - k) = 16 frames
        assert!((5..60).contains(&found), "{found}");
        let mut down = Cusum::new(0.5, 8.0);
        assert!(delay(|z| down.update(z), &noise[..2000], |_| -1.0).is_some());
    }

    #[test]
    fn a_jump_needs_its_persistence_and_clears_after_its_release() {
        let mut j = Jump::new(5.0, 3, 10);
        assert!(!j.update(9.0) && !j.update(9.0));
        assert!(j.update(9.0), "third frame above");
        assert!(j.update(3.0), "between half and full threshold: held");
        for _ in 0..9 {
            assert!(j.update(0.0));
        }
        assert!(!j.update(0.0), "cleared after 10 quiet frames");
        let noise = normals(5, 100_000);
        let mut quiet = Jump::new(5.0, 3, 10);
        assert_eq!(noise.iter().filter(|z| quiet.update(**z)).count(), 0);
    }

    #[test]
    fn the_variance_test_finds_triple_noise_and_not_plain_noise() {
        let noise = normals(9, 100_000);
        let mut quiet = Variance::new(200.0, 2.0);
        assert_eq!(noise.iter().filter(|z| quiet.update(**z)).count(), 0);
        let mut test = Variance::new(200.0, 2.0);
        let loud: Vec<f64> = noise[..5000].iter().map(|z| 3.0 * z).collect();
        let found = delay(|z| test.update(z), &loud, |_| 0.0).expect("found");
        // the mean of z^2 moves from 1 towards 9 with time constant 200: past 2 after ~27 frames
        assert!((5..100).contains(&found), "{found}");
        // a ramp's steps have a mean and no spread: once its start has left the window, no
        // alarm, however steep
        let mut ramp = Variance::new(200.0, 2.0);
        (0..2000).for_each(|_| {
            ramp.update(40.0);
        });
        assert!((0..5000).all(|_| !ramp.update(40.0)));
        // a held input settles to zero instead of decaying through the subnormals
        let mut held = Variance::new(24.0, 2.0);
        (0..100_000).for_each(|_| {
            held.update(0.0);
        });
        assert_eq!(held.statistic(), 0.0);
        // samples four frames apart weigh four frames each: the window keeps its time
        let (mut every, mut fourth) = (Variance::new(24.0, 2.0), Variance::new(24.0, 2.0));
        for z in &noise[..400] {
            every.update(3.0 * z);
        }
        for z in noise[..100].iter() {
            fourth.update_spanning(3.0 * z, 4);
        }
        assert!(
            (every.statistic() / fourth.statistic() - 1.0).abs() < 0.5,
            "{} {}",
            every.statistic(),
            fourth.statistic()
        );
        assert!(fourth.standing());
        // a sample slower than a quarter of the window starts the test afresh, in no alarm
        assert!(!fourth.update_spanning(3.0 * noise[100], 7));
        assert_eq!(fourth.statistic(), 1.0);
    }
}
