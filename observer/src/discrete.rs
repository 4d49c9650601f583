//! The exact zero-order-hold discretisation of the continuous observer, cached per frame period.
//!
//! With u and y held over a frame, `d/dt xhat = F xhat + G w` (F = A - H C, G = [B, H], w = [du, dy])
//! is linear time-invariant, so over dt
//! `exp([[F, G], [0, 0]] dt) = [[Ad, Gd], [0, I]]` gives `xhat+ = Ad xhat + Gd w` exactly.
//! Frame times are whole microseconds, so the periods a run sees are few (SITL at 1200 Hz
//! alternates 833 and 834 us): each is computed once and kept in a small cache.

use nalgebra::SMatrix;

use crate::expm::expm;
use crate::model::StateMatrix;
use crate::state::{N_INPUTS, N_STATES};

/// Width of the held input w = [du (4), dy padded to the 12 states].
pub const DRIVE: usize = N_INPUTS + N_STATES;
const AUGMENTED: usize = N_STATES + DRIVE;

/// The input matrix G = [B, H] of the continuous observer, H padded with zero columns for the
/// channels that are not measured.
pub type DriveMatrix = SMatrix<f64, N_STATES, DRIVE>;

/// The discrete update for one frame period.
#[derive(Debug, Clone, PartialEq)]
pub struct Discretisation {
    /// Frame period, us.
    pub dt_us: u64,
    /// State transition exp(F dt).
    pub ad: StateMatrix,
    /// Held-input gain: integral of exp(F s) G over the period.
    pub gd: DriveMatrix,
}

/// Discretises `(F, G)` over `dt_us` microseconds; None if the matrices are not finite.
pub fn discretise(f: &StateMatrix, g: &DriveMatrix, dt_us: u64) -> Option<Discretisation> {
    let dt = dt_us as f64 * 1e-6;
    let mut m = SMatrix::<f64, AUGMENTED, AUGMENTED>::zeros();
    m.fixed_view_mut::<N_STATES, N_STATES>(0, 0)
        .copy_from(&(f * dt));
    m.fixed_view_mut::<N_STATES, DRIVE>(0, N_STATES)
        .copy_from(&(g * dt));
    let e = expm(&m)?;
    Some(Discretisation {
        dt_us,
        ad: e.fixed_view::<N_STATES, N_STATES>(0, 0).into_owned(),
        gd: e.fixed_view::<N_STATES, DRIVE>(0, N_STATES).into_owned(),
    })
}

/// How many frame periods are kept.
pub const CACHE_SLOTS: usize = 4;

/// Discretisations of one continuous observer for the few periods a run uses, least recently used
/// evicted. Lookup and refill work on the stack only.
#[derive(Debug, Clone)]
pub struct DiscretisationCache {
    f: StateMatrix,
    g: DriveMatrix,
    slots: [Option<(u64, Discretisation)>; CACHE_SLOTS],
    clock: u64,
    computed: u64,
}

impl DiscretisationCache {
    /// An empty cache for the continuous observer `(F, G)`, which must be finite.
    pub fn new(f: StateMatrix, g: DriveMatrix) -> Self {
        DiscretisationCache {
            f,
            g,
            slots: [None, None, None, None],
            clock: 0,
            computed: 0,
        }
    }

    /// The discretisation over `dt_us`, computed now if not cached.
    pub fn get(&mut self, dt_us: u64) -> &Discretisation {
        self.clock += 1;
        let clock = self.clock;
        let index = match self
            .slots
            .iter()
            .position(|s| matches!(s, Some((_, d)) if d.dt_us == dt_us))
        {
            Some(i) => i,
            None => {
                let i = (0..CACHE_SLOTS)
                    .min_by_key(|&i| self.slots[i].as_ref().map_or(0, |(used, _)| *used))
                    .expect("the cache has slots");
                let d =
                    discretise(&self.f, &self.g, dt_us).expect("the continuous observer is finite");
                self.computed += 1;
                self.slots[i] = Some((clock, d));
                i
            }
        };
        let slot = self.slots[index].as_mut().expect("slot just filled");
        slot.0 = clock;
        &slot.1
    }

    /// How many discretisations have been computed (cache misses) so far.
    pub fn computed(&self) -> u64 {
        self.computed
    }
}
