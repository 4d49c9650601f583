//! Flights of the built-in simulator through the service's frame loop, and detection campaigns
//! of them: the simulator as a frame source and the flights it flies in-process ([`flight`]:
//! a campaign's flights, the demo's fault-free baseline, calibration flights), the flights drawn
//! from seeds ([`flights`]), flown on every core ([`run`]), their scores ([`score`]: detection
//! rate, delays, classes named, false alarms per flight hour) and tables ([`tables`]), and one
//! flight's alarms against its faults' windows ([`verdict`]).

pub mod flight;
pub mod flights;
pub mod run;
pub mod score;
pub mod tables;
pub mod verdict;
