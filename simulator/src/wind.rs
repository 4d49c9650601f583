//! Wind, with SITL's parameters and meanings: a mean wind of `SIM_WIND_SPD` m/s blowing from
//! `SIM_WIND_DIR` degrees (true, where it comes from: 180 is a wind from the south), and
//! turbulence of `SIM_WIND_TURB` m/s changing over `SIM_WIND_TC` seconds. The turbulence is a
//! first-order Gauss-Markov process per axis (standard deviation `turbulence` horizontally, half
//! of it vertically), drawn from a stream of its own so that wind changes nothing else. It acts in
//! the dynamics, through the drag on the velocity relative to the air, not in any sensor.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// The wind's parameters (`[wind]` of the simulator's settings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindSpec {
    /// Mean speed, m/s (SIM_WIND_SPD).
    pub speed: f64,
    /// Where it blows from, degrees true (SIM_WIND_DIR).
    pub direction_deg: f64,
    /// Turbulence, m/s (SIM_WIND_TURB).
    pub turbulence: f64,
    /// Time over which the turbulence changes, s (SIM_WIND_TC).
    pub time_constant_s: f64,
}

impl Default for WindSpec {
    /// SITL's defaults: calm, from the south, turbulence changing over 5 s.
    fn default() -> Self {
        WindSpec {
            speed: 0.0,
            direction_deg: 180.0,
            turbulence: 0.0,
            time_constant_s: 5.0,
        }
    }
}

impl WindSpec {
    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [("speed", self.speed), ("turbulence", self.turbulence)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("wind.{name} = {v} must be 0 or more m/s"));
            }
        }
        if !self.direction_deg.is_finite() {
            return Err(format!(
                "wind.direction_deg = {} is not finite",
                self.direction_deg
            ));
        }
        if !(self.time_constant_s.is_finite() && self.time_constant_s > 0.0) {
            return Err(format!(
                "wind.time_constant_s = {} must be above 0 s",
                self.time_constant_s
            ));
        }
        Ok(())
    }
}

/// The wind of one flight.
#[derive(Debug)]
pub struct Wind {
    mean: Vector3<f64>,
    turbulence: Vector3<f64>,
    time_constant_s: f64,
    gust: Vector3<f64>,
    rng: StdRng,
}

impl Wind {
    /// The wind `spec` describes; `seed` draws its turbulence.
    pub fn new(spec: &WindSpec, seed: u64) -> Wind {
        let (s, c) = spec.direction_deg.to_radians().sin_cos();
        Wind {
            // blowing from the direction: the air moves the other way
            mean: -spec.speed * Vector3::new(c, s, 0.0),
            turbulence: spec.turbulence * Vector3::new(1.0, 1.0, 0.5),
            time_constant_s: spec.time_constant_s,
            gust: Vector3::zeros(),
            rng: StdRng::seed_from_u64(seed ^ 0x0057_1d0a),
        }
    }

    /// The air's velocity, NED, m/s, after another `dt` s.
    pub fn step(&mut self, dt: f64) -> Vector3<f64> {
        if self.turbulence != Vector3::zeros() {
            let decay = (-dt / self.time_constant_s).exp();
            let spread = (1.0 - decay * decay).sqrt();
            for i in 0..3 {
                let n = normal(&mut self.rng);
                self.gust[i] = decay * self.gust[i] + spread * self.turbulence[i] * n;
            }
        }
        self.mean + self.gust
    }
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wind_from_the_south_blows_north_and_turbulence_has_its_spread() {
        let mut calm = Wind::new(&WindSpec::default(), 1);
        assert_eq!(calm.step(0.01), Vector3::zeros());
        let spec = WindSpec {
            speed: 5.0,
            turbulence: 2.0,
            ..WindSpec::default()
        };
        let mut wind = Wind::new(&spec, 1);
        // 3000 s: the mean's standard error is 2 sqrt(2 * 5 / 3000) = 0.12 m/s
        let dt = 0.01;
        let samples: Vec<Vector3<f64>> = (0..300_000).map(|_| wind.step(dt)).collect();
        let mean = samples.iter().sum::<Vector3<f64>>() / samples.len() as f64;
        assert!((mean.x - 5.0).abs() < 0.4 && mean.y.abs() < 0.4, "{mean}");
        let var =
            samples.iter().map(|s| (s.x - mean.x).powi(2)).sum::<f64>() / samples.len() as f64;
        assert!(
            (var.sqrt() - 2.0).abs() < 0.3,
            "north spread {}",
            var.sqrt()
        );
        assert!(
            WindSpec {
                speed: -1.0,
                ..spec.clone()
            }
            .validate()
            .is_err()
        );
    }
}
