//! What a channel's residual looks like in fault-free flight, learnt in one pass (Welford's
//! update, B. P. Welford, Technometrics 4(3), 1962): its mean, its standard deviation, and its
//! lag-1 autocorrelation, which says how far a detector must look past single frames (the
//! residuals of a Luenberger observer are far from white: 0.97 to 1.0 at 1200 Hz here).

/// Running statistics of one channel's residual.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelStats {
    count: u64,
    mean: f64,
    /// Sum of squared deviations from the running mean.
    m2: f64,
    /// Sum of products of successive deviations, and the previous sample.
    lag_sum: f64,
    previous: Option<f64>,
    first: f64,
    /// Largest deviation seen from the running mean at its time, for a quick look at the tails.
    extreme: f64,
}

impl ChannelStats {
    /// Takes one residual; NaN (a frame not taken) breaks the sequence.
    pub fn add(&mut self, r: f64) {
        if !r.is_finite() {
            self.previous = None;
            return;
        }
        self.count += 1;
        if self.count == 1 {
            self.first = r;
        }
        let delta = r - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (r - self.mean);
        self.extreme = self.extreme.max(delta.abs());
        if let Some(p) = self.previous {
            // products about the provisional mean; corrected in `autocorrelation`
            self.lag_sum += (p - self.first) * (r - self.first);
        }
        self.previous = Some(r);
    }

    /// Samples taken.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Mean.
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// Standard deviation (population).
    pub fn sigma(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.m2 / self.count as f64).sqrt()
        }
    }

    /// Lag-1 autocorrelation, about the mean (approximate across breaks in the sequence).
    pub fn autocorrelation(&self) -> f64 {
        let var = self.m2 / self.count.max(1) as f64;
        if self.count < 2 || var == 0.0 {
            return 0.0;
        }
        // sum (x_{k-1} - m)(x_k - m) = sum (a_{k-1} - d)(a_k - d) with a = x - first, d = m - first;
        // the cross terms are approximated by the pairs' count times d^2
        let d = self.mean - self.first;
        let pairs = (self.count - 1) as f64;
        (self.lag_sum / pairs - d * d) / var
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ar1_sequence_gives_back_its_mean_sigma_and_correlation() {
        // x_k = m + rho (x_{k-1} - m) + e_k, e uniform: stationary sigma = s_e / sqrt(1 - rho^2)
        let (m, rho) = (2.5, 0.9);
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut stats = ChannelStats::default();
        let mut x = m;
        for _ in 0..400_000 {
            x = m + rho * (x - m) + uniform();
            stats.add(x);
        }
        let sigma = (1.0f64 / 12.0).sqrt() / (1.0 - rho * rho).sqrt();
        assert!((stats.mean() - m).abs() < 0.01, "{}", stats.mean());
        assert!(
            (stats.sigma() / sigma - 1.0).abs() < 0.02,
            "{}",
            stats.sigma()
        );
        assert!(
            (stats.autocorrelation() - rho).abs() < 0.01,
            "{}",
            stats.autocorrelation()
        );
        assert_eq!(stats.count(), 400_000);
        // a frame not taken is skipped, not counted
        stats.add(f64::NAN);
        assert_eq!(stats.count(), 400_000);
    }
}
