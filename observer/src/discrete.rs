//! The exact zero-order-hold discretisation of the continuous observer, cached per frame period.
//!
//! With u and y held over a frame, `d/dt xhat = F xhat + G w` (F = A - H C, G = [B - H D, H],
//! w = [du, dy]) is linear time-invariant, so over dt `xhat+ = Ad xhat + Gd w` exactly, with
//! `Ad = exp(F dt)` and `Gd = Phi G`, `Phi = int_0^dt exp(F s) ds`. Both come from one exponential
//! of the 24 x 24 `[[F, I], [0, 0]] dt` (whose upper blocks are `Ad` and `Phi`; Van Loan, "Computing
//! integrals involving the matrix exponential", IEEE TAC 23(3), 1978), whatever the number of
//! output channels.
//! Frame times are whole microseconds, so the periods a run sees are few (SITL at 1200 Hz
//! alternates 833 and 834 us): each is computed once and kept in a small cache.

use nalgebra::{SMatrix, SVector};

use crate::expm::expm;
use crate::model::{StateMatrix, StateVector};
use crate::output::N_OUTPUTS;
use crate::state::{N_INPUTS, N_STATES};

/// Width of the held input w = [du (4), dy of the measured channels (at most 28)].
pub const DRIVE: usize = N_INPUTS + N_OUTPUTS;
/// Width of a frame's update `[Ad, Gd]`.
pub const AUGMENTED: usize = N_STATES + DRIVE;

/// The input matrix G = [B - H D, H] of the continuous observer: H's columns are the measured
/// channels in their order, then zero columns up to every channel.
pub type DriveMatrix = SMatrix<f64, N_STATES, DRIVE>;

/// The held input w = [du, dy] of one frame.
pub type DriveVector = SVector<f64, DRIVE>;

/// The discrete update for one frame period.
#[derive(Debug, Clone, PartialEq)]
pub struct Discretisation {
    /// Frame period, us.
    pub dt_us: u64,
    /// `[Ad, Gd]`: the state transition exp(F dt) beside the held-input gain (the integral of
    /// exp(F s) G over the period), so that a frame is one product with `[xhat; w]`.
    pub update: SMatrix<f64, N_STATES, AUGMENTED>,
    /// Columns of `update` that are not all zero: the state's and the inputs' and measured
    /// channels' (the rest multiply nothing).
    pub used: usize,
}

impl Discretisation {
    /// `Ad xhat + Gd w`, as one product with `[xhat; w]` over the columns in use: column by column
    /// into a 12-wide accumulator that stays in registers.
    pub fn advance(&self, xhat: &StateVector, w: &DriveVector) -> StateVector {
        let mut z = [0.0; AUGMENTED];
        z[..N_STATES].copy_from_slice(xhat.as_slice());
        z[N_STATES..].copy_from_slice(w.as_slice());
        let columns: &[[f64; N_STATES]; AUGMENTED] = &self.update.data.0;
        let mut acc = [0.0; N_STATES];
        for (column, zj) in columns[..self.used].iter().zip(z) {
            for i in 0..N_STATES {
                acc[i] += column[i] * zj;
            }
        }
        StateVector::from(acc)
    }
}

/// Discretises `(F, G)` over `dt_us` microseconds; None if the matrices are not finite.
pub fn discretise(f: &StateMatrix, g: &DriveMatrix, dt_us: u64) -> Option<Discretisation> {
    let dt = dt_us as f64 * 1e-6;
    let mut m = SMatrix::<f64, { 2 * N_STATES }, { 2 * N_STATES }>::zeros();
    m.fixed_view_mut::<N_STATES, N_STATES>(0, 0)
        .copy_from(&(f * dt));
    m.fixed_view_mut::<N_STATES, N_STATES>(0, N_STATES)
        .fill_with_identity();
    m.fixed_view_mut::<N_STATES, N_STATES>(0, N_STATES)
        .scale_mut(dt);
    if !g.iter().all(|v| v.is_finite()) {
        return None;
    }
    let e = expm(&m)?;
    let phi = e.fixed_view::<N_STATES, N_STATES>(0, N_STATES);
    let mut update = SMatrix::<f64, N_STATES, AUGMENTED>::zeros();
    update
        .fixed_view_mut::<N_STATES, N_STATES>(0, 0)
        .copy_from(&e.fixed_view::<N_STATES, N_STATES>(0, 0));
    update
        .fixed_view_mut::<N_STATES, DRIVE>(0, N_STATES)
        .copy_from(&(phi * g));
    let used = N_STATES
        + (0..DRIVE)
            .rev()
            .find(|&j| g.column(j).iter().any(|v| *v != 0.0))
            .map_or(0, |j| j + 1);
    Some(Discretisation {
        dt_us,
        update,
        used,
    })
}

/// How many frame periods are kept.
pub const CACHE_SLOTS: usize = 4;
/// A period looked up within this many lookups counts as in use.
pub const RECENT: u64 = 64;

/// Discretisations of one continuous observer for the few periods a run uses, least recently used
/// evicted. Lookup and refill work on the stack only.
#[derive(Debug, Clone)]
pub struct DiscretisationCache {
    f: StateMatrix,
    g: DriveMatrix,
    /// The period each slot holds (kept apart from the matrices so a lookup reads one cache line).
    periods: [Option<u64>; CACHE_SLOTS],
    last_used: [u64; CACHE_SLOTS],
    entries: [Discretisation; CACHE_SLOTS],
    clock: u64,
    computed: u64,
}

impl DiscretisationCache {
    /// An empty cache for the continuous observer `(F, G)`, which must be finite.
    pub fn new(f: StateMatrix, g: DriveMatrix) -> Self {
        let empty = Discretisation {
            dt_us: 0,
            update: SMatrix::zeros(),
            used: 0,
        };
        DiscretisationCache {
            f,
            g,
            periods: [None; CACHE_SLOTS],
            last_used: [0; CACHE_SLOTS],
            entries: std::array::from_fn(|_| empty.clone()),
            clock: 0,
            computed: 0,
        }
    }

    /// The discretisation over `dt_us`, computed now if not cached.
    pub fn get(&mut self, dt_us: u64) -> &Discretisation {
        self.clock += 1;
        let index = match self.periods.iter().position(|&p| p == Some(dt_us)) {
            Some(i) => i,
            None => {
                let i = (0..CACHE_SLOTS)
                    .min_by_key(|&i| self.last_used[i])
                    .expect("the cache has slots");
                self.entries[i] =
                    discretise(&self.f, &self.g, dt_us).expect("the continuous observer is finite");
                self.periods[i] = Some(dt_us);
                self.computed += 1;
                i
            }
        };
        self.last_used[index] = self.clock;
        &self.entries[index]
    }

    /// Switches to another continuous observer `(F, G)` (finite). The periods used within the
    /// last [`RECENT`] lookups are recomputed at once, so that the next frames find them; older
    /// ones (a gap's long period) are dropped.
    pub fn switch_to(&mut self, f: StateMatrix, g: DriveMatrix) {
        self.f = f;
        self.g = g;
        for i in 0..CACHE_SLOTS {
            let Some(dt_us) = self.periods[i] else {
                continue;
            };
            if self.clock - self.last_used[i] < RECENT {
                self.entries[i] =
                    discretise(&self.f, &self.g, dt_us).expect("the continuous observer is finite");
                self.computed += 1;
            } else {
                self.periods[i] = None;
            }
        }
    }

    /// How many discretisations have been computed (cache misses) so far.
    pub fn computed(&self) -> u64 {
        self.computed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::design::Design;

    #[test]
    fn switching_recomputes_the_periods_in_use_and_drops_old_ones() {
        let config = Config::default();
        let (f0, g0) = Design::new(&config).unwrap().continuous();
        let (f1, g1) = Design::at_yaw(&config, 1.0).unwrap().continuous();
        let mut cache = DiscretisationCache::new(f0, g0);
        cache.get(3332);
        for k in 0..100 {
            cache.get(833 + k % 2);
        }
        assert_eq!(cache.computed(), 3);
        cache.switch_to(f1, g1);
        // 833 and 834 recomputed for the new observer, the gap's 3332 dropped
        assert_eq!(cache.computed(), 5);
        for dt in [833, 834] {
            assert_eq!(
                cache.get(dt).update,
                discretise(&f1, &g1, dt).unwrap().update
            );
        }
        assert_eq!(cache.computed(), 5);
        cache.get(3332);
        assert_eq!(cache.computed(), 6);
        assert_eq!(
            cache.get(3332).update,
            discretise(&f1, &g1, 3332).unwrap().update
        );
    }
}
