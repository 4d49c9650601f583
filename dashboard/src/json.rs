//! JSON written by hand into a reused buffer, for the messages sent at the frame rate.

use std::fmt::Write as _;

/// Appends `,"name":value` for each finite value (JSON has no NaN: a channel not measured is
/// left out).
pub(crate) fn fields<'a>(out: &mut String, values: impl Iterator<Item = (&'a str, f64)>) {
    for (name, v) in values.filter(|(_, v)| v.is_finite()) {
        let _ = write!(out, ",\"{name}\":{v}");
    }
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
