//! Detection campaigns on the built-in simulator: the flights, drawn from seeds ([`flights`]),
//! flown on every core by a caller's flight function ([`run`]: the service flies each through its
//! pipeline and the autopilot-like gate), and their scores ([`score`]): detection rate, delays,
//! classes named, false alarms per flight hour; and one flight's alarms against its faults'
//! windows ([`verdict`]).

pub mod flights;
pub mod run;
pub mod score;
pub mod verdict;
