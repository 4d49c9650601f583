//! The tail of a test's fault-free statistic, from which its threshold follows for a false-alarm
//! rate: the statistic's maximum over each block of [`BLOCK_S`] of flight, fitted by a Gumbel
//! distribution (the extreme-value law of the maxima of a light-tailed series; E. J. Gumbel,
//! "Statistics of Extremes", 1958) by probability-weighted moments (J. R. M. Hosking, J. R.
//! Wallis and E. F. Wood, Technometrics 27(3), 1985). Exceedances of a high level are rare and
//! far apart, so they come as a Poisson stream whose rate per block is `exp(-(u - mu) / beta)`:
//! a rate per hour sets the level, and a level has a rate.
//!
//! The fit's uncertainty comes from the blocks themselves, resampled with replacement
//! ([`Bootstrap`]), all tests' maxima of a block together so that their dependence is kept.

/// Seconds of tested flight per block whose maximum the fit takes.
pub const BLOCK_S: f64 = 30.0;

/// Euler-Mascheroni constant: the mean of the standard Gumbel distribution.
const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;

/// A Gumbel distribution of block maxima: `P(max <= x) = exp(-exp(-(x - location) / scale))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gumbel {
    /// Location (the mode), in the statistic's unit.
    pub location: f64,
    /// Scale (0 for a statistic that never moves).
    pub scale: f64,
}

impl Gumbel {
    /// The fit to the block maxima `sorted` (ascending), each weighted by how often it is taken
    /// (`weight`, all ones for the sample itself): the first two probability-weighted moments.
    fn fit_weighted(sorted: &[f64], weight: impl Fn(usize) -> u32) -> Option<Gumbel> {
        let n: u32 = (0..sorted.len()).map(&weight).sum();
        if n < 2 {
            return None;
        }
        let (mut b0, mut b1, mut rank) = (0.0, 0.0, 0u64);
        for (i, &x) in sorted.iter().enumerate() {
            let c = u64::from(weight(i));
            if c == 0 {
                continue;
            }
            // ranks rank .. rank + c - 1 (0-based): the sum of rank / (n - 1) over them
            let ranks = (c * (2 * rank + c - 1)) as f64 / 2.0;
            b0 += x * c as f64;
            b1 += x * ranks / f64::from(n - 1);
            rank += c;
        }
        let (b0, b1) = (b0 / f64::from(n), b1 / f64::from(n));
        let scale = ((2.0 * b1 - b0) / std::f64::consts::LN_2).max(0.0);
        Some(Gumbel {
            location: b0 - EULER_GAMMA * scale,
            scale,
        })
    }

    /// The fit to the block maxima `sorted` (ascending); none with fewer than two.
    pub fn fit(sorted: &[f64]) -> Option<Gumbel> {
        Gumbel::fit_weighted(sorted, |_| 1)
    }

    /// Exceedances of `level` per hour of flight.
    pub fn rate_per_hour(&self, level: f64) -> f64 {
        let per_block = if self.scale > 0.0 {
            (-(level - self.location) / self.scale).exp()
        } else if level < self.location {
            f64::INFINITY
        } else {
            0.0
        };
        per_block * 3600.0 / BLOCK_S
    }

    /// The level exceeded `per_hour` times per hour of flight.
    pub fn level(&self, per_hour: f64) -> f64 {
        self.location + self.scale * (3600.0 / BLOCK_S / per_hour).ln()
    }
}

/// Replicates of a fit from its blocks resampled with replacement.
pub const REPLICATES: usize = 400;

/// The bootstrap of several tests' fits over the same blocks: each replicate draws the blocks'
/// counts once, and every test refits on them.
#[derive(Debug, Clone)]
pub struct Bootstrap {
    /// Per replicate, how often each block is drawn.
    counts: Vec<Vec<u32>>,
}

impl Bootstrap {
    /// [`REPLICATES`] resamplings of `blocks` blocks, from a fixed seed (a calibration gives the
    /// same interval at every run).
    pub fn new(blocks: usize) -> Bootstrap {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            // xorshift64*: reproducible, and independent of any crate's stream
            state ^= state >> 12;
            state ^= state << 25;
            state ^= state >> 27;
            state.wrapping_mul(0x2545_f491_4f6c_dd1d)
        };
        let counts = (0..REPLICATES)
            .map(|_| {
                let mut c = vec![0u32; blocks];
                for _ in 0..blocks {
                    c[(next() % blocks as u64) as usize] += 1;
                }
                c
            })
            .collect();
        Bootstrap { counts }
    }

    /// Each replicate's fit of one test whose block maxima are `maxima` (in block order).
    pub fn fits(&self, maxima: &[f64]) -> Vec<Option<Gumbel>> {
        let mut order: Vec<usize> = (0..maxima.len()).collect();
        order.sort_by(|&a, &b| maxima[a].total_cmp(&maxima[b]));
        let sorted: Vec<f64> = order.iter().map(|&i| maxima[i]).collect();
        self.counts
            .iter()
            .map(|c| Gumbel::fit_weighted(&sorted, |k| c[order[k]]))
            .collect()
    }
}

/// The `q` quantile of `values` (sorted in place; NaN last).
pub fn quantile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let at = (q * (values.len() - 1) as f64).round() as usize;
    values[at]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform numbers in (0, 1) from a fixed seed.
    fn uniforms(mut s: u64) -> impl FnMut() -> f64 {
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
    }

    /// A standard normal number (Box-Muller).
    fn normal(u: &mut impl FnMut() -> f64) -> f64 {
        (-2.0 * u().ln()).sqrt() * (std::f64::consts::TAU * u()).cos()
    }

    #[test]
    fn the_fit_recovers_a_gumbel_distribution_it_is_given() {
        let mut u = uniforms(7);
        let truth = Gumbel {
            location: 3.0,
            scale: 0.4,
        };
        // inverse of the distribution function
        let mut x: Vec<f64> = (0..20_000)
            .map(|_| truth.location - truth.scale * (-u().ln()).ln())
            .collect();
        x.sort_by(f64::total_cmp);
        let fit = Gumbel::fit(&x).unwrap();
        assert!((fit.location - 3.0).abs() < 0.01, "{fit:?}");
        assert!((fit.scale - 0.4).abs() < 0.01, "{fit:?}");
        // level and rate are each other's inverse
        let level = fit.level(0.05);
        assert!((fit.rate_per_hour(level) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn the_predicted_rate_matches_the_exceedances_of_the_maxima_of_a_correlated_series() {
        // an AR(1) series of unit variance and lag-1 correlation 0.9, read in blocks of 600
        // samples standing for BLOCK_S; fitted on 400 blocks, the level exceeded once per 50
        // blocks is checked on 20 000 other blocks, and its rate is the fit's within 35 %
        let mut u = uniforms(11);
        let rho: f64 = 0.9;
        let mut x = 0.0;
        let mut block_max = |u: &mut dyn FnMut() -> f64| {
            let mut m = f64::MIN;
            for _ in 0..600 {
                let e = (-2.0 * u().ln()).sqrt() * (std::f64::consts::TAU * u()).cos();
                x = rho * x + (1.0 - rho * rho).sqrt() * e;
                m = m.max(x.abs());
            }
            m
        };
        let mut fitted: Vec<f64> = (0..400).map(|_| block_max(&mut u)).collect();
        fitted.sort_by(f64::total_cmp);
        let fit = Gumbel::fit(&fitted).unwrap();
        let per_hour = 3600.0 / BLOCK_S / 50.0;
        let level = fit.level(per_hour);
        let held_out = 20_000;
        let over = (0..held_out).filter(|_| block_max(&mut u) > level).count();
        let measured = over as f64 / held_out as f64 * 3600.0 / BLOCK_S;
        assert!(
            (measured / per_hour - 1.0).abs() < 0.35,
            "predicted {per_hour:.2} per hour at {level:.3}, measured {measured:.2}"
        );
    }

    #[test]
    fn the_bootstrap_brackets_the_fit_and_narrows_with_more_blocks() {
        let mut u = uniforms(3);
        let width = |n: usize, u: &mut dyn FnMut() -> f64| {
            let maxima: Vec<f64> = (0..n)
                .map(|_| {
                    (0..200)
                        .map(|_| normal(&mut || u()).abs())
                        .fold(0.0, f64::max)
                })
                .collect();
            let mut sorted = maxima.clone();
            sorted.sort_by(f64::total_cmp);
            let fit = Gumbel::fit(&sorted).unwrap();
            let level = fit.level(1.0);
            let mut rates: Vec<f64> = Bootstrap::new(n)
                .fits(&maxima)
                .iter()
                .map(|f| f.unwrap().rate_per_hour(level))
                .collect();
            let (lo, hi) = (quantile(&mut rates, 0.025), quantile(&mut rates, 0.975));
            assert!(lo < 1.0 && 1.0 < hi, "{lo} {hi}");
            hi / lo
        };
        let (few, many) = (width(100, &mut u), width(1600, &mut u));
        // the interval's width goes as 1 / sqrt(blocks): 16 times the blocks, a quarter the log
        assert!(many.ln() < 0.4 * few.ln(), "{few} {many}");
    }
}
