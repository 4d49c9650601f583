//! One module per subcommand: argument parsing and reporting; the work is in the `observer` crate.

pub mod gain;
pub mod place;

use faer::c64;

/// A complex number as the `[re, im]` pair the JSON interfaces use.
pub fn pair(z: c64) -> [f64; 2] {
    [z.re, z.im]
}
