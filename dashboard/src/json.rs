//! JSON written by hand into a reused buffer, for the messages sent at the frame rate.

use std::fmt::Write as _;

/// Appends `,"name":value` for each finite value (JSON has no NaN: a channel not measured is
/// left out).
pub(crate) fn fields<'a>(out: &mut String, values: impl Iterator<Item = (&'a str, f64)>) {
    for (name, v) in values.filter(|(_, v)| v.is_finite()) {
        let _ = write!(out, ",\"{name}\":");
        number(out, v);
    }
}

/// Appends a finite `v` in at most 24 characters, exactly (it parses back to the same bits):
/// plain decimals between 1e-5 and 1e16 in magnitude, exponent notation beyond, where plain
/// decimals would run to hundreds of digits.
pub(crate) fn number(out: &mut String, v: f64) {
    let _ = if v == 0.0 || (1e-5..1e16).contains(&v.abs()) {
        write!(out, "{v}")
    } else {
        write!(out, "{v:e}")
    };
}

/// Appends `,"key":{"name":value,...}` over the finite values.
pub(crate) fn object<'a>(
    out: &mut String,
    key: &str,
    values: impl Iterator<Item = (&'a str, f64)>,
) {
    let _ = write!(out, ",\"{key}\":{{");
    let start = out.len();
    fields(out, values);
    if out.len() > start {
        out.remove(start);
    }
    out.push('}');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short_and_exact_at_every_magnitude() {
        for v in [
            0.0,
            -0.0,
            1.0,
            -123.456_789_012_345,
            1e-5,
            9.999_999_999_999_999e-6,
            -1.234_567_890_123_456_7e-300,
            f64::MIN_POSITIVE,
            5e-324,
            1e16,
            f64::MAX,
            -f64::MAX,
        ] {
            let mut out = String::new();
            number(&mut out, v);
            assert!(out.len() <= 24, "{out}");
            let back: f64 = serde_json::from_str(&out).expect("a JSON number");
            assert_eq!(back.to_bits(), v.to_bits(), "{out}");
        }
    }
}
