//! Draws a [`Figure`] with plotters, into PNG or SVG, with the embedded font.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::{Figure, FigureError, Interval, Trace};

/// The file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A raster image.
    Png,
    /// A vector image.
    Svg,
}

impl Format {
    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }
}

/// Width of a figure, pixels.
pub const WIDTH: u32 = 1800;
/// Height of one row (one channel), pixels.
pub const ROW: u32 = 260;
/// Height of the title, pixels.
pub const TITLE: u32 = 50;

/// The measurement's colour.
pub const MEASUREMENT: RGBColor = RGBColor(120, 120, 120);
/// The estimate's colour.
pub const ESTIMATE: RGBColor = RGBColor(21, 101, 192);
/// The residual's colour.
pub const RESIDUAL: RGBColor = RGBColor(198, 40, 40);
/// The alarm band's colour (dashed).
pub const BAND: RGBColor = RGBColor(46, 125, 50);
/// A fault's true window (shaded at 25 %).
pub const FAULT: RGBColor = RGBColor(255, 167, 38);
/// An alarm interval (shaded at 20 %).
pub const ALARM: RGBColor = RGBColor(229, 57, 53);

const FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
const SANS: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // the font is ours and valid: a failure here is a build error, caught by the tests
        if plotters::style::register_font(SANS, FontStyle::Normal, FONT).is_err() {
            panic!("the embedded DejaVu Sans does not load");
        }
    });
}

/// Draws `figure` into `dir/NAME.EXT`; returns the file's path.
pub fn render(
    figure: &Figure,
    dir: &Path,
    format: Format,
) -> Result<std::path::PathBuf, FigureError> {
    register_font();
    let path = dir.join(format!("{}.{}", figure.name, format.extension()));
    let size = (WIDTH, TITLE + ROW * figure.traces.len() as u32);
    let drawn = match format {
        Format::Png => {
            let root = BitMapBackend::new(&path, size).into_drawing_area();
            draw(&root, figure).and_then(|()| root.present().map_err(|e| e.to_string()))
        }
        Format::Svg => {
            let root = SVGBackend::new(&path, size).into_drawing_area();
            draw(&root, figure).and_then(|()| root.present().map_err(|e| e.to_string()))
        }
    };
    drawn.map_err(|reason| FigureError::Draw {
        path: path.clone(),
        reason,
    })?;
    Ok(path)
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, figure: &Figure) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (title, body) = root.split_vertically(TITLE);
    title.titled(&figure.title, (SANS, 26)).map_err(e)?;
    let cells = body.split_evenly((figure.traces.len(), 2));
    let t0 = figure.time_s.first().copied().unwrap_or(0.0);
    let t1 = figure.time_s.last().copied().unwrap_or(1.0).max(t0 + 1e-3);
    // the plots run on past the data's end by a quarter and more, where the legend sits over no
    // data
    let x_end = t1 + LEGEND_ROOM * (t1 - t0);
    for (k, trace) in figure.traces.iter().enumerate() {
        let c = trace.channel;
        // the measurement wide beneath, the estimate thin above it: both stay visible
        let values = [
            (
                &trace.measurement,
                MEASUREMENT.stroke_width(3),
                "measurement",
            ),
            (&trace.estimate, ESTIMATE.stroke_width(1), "estimate"),
        ];
        let (lo, hi) = range(values.iter().flat_map(|(v, ..)| v.iter().copied()), None);
        let mut chart = new_chart(
            &cells[2 * k],
            &format!("{c} ({}): measurement and estimate", c.unit()),
            t0..x_end,
            lo..hi,
        )
        .map_err(e)?;
        shade(&mut chart, &figure.faults, &figure.alarms, (lo, hi)).map_err(e)?;
        for (v, style, label) in values {
            // segment by segment: a wide polyline's mitred joins shoot far past a sharp turn
            // (out of the plot, below its axis), while segments drawn apart have no joins
            let points = envelope(&figure.time_s, v, t0, t1);
            chart
                .draw_series(
                    points
                        .windows(2)
                        .map(|w| PathElement::new([w[0], w[1]], style)),
                )
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
        }
        legend(&mut chart).map_err(e)?;
        let (lo, hi) = range(trace.residual.iter().copied(), trace.band);
        let mut chart = new_chart(
            &cells[2 * k + 1],
            &format!("{c} residual ({})", c.unit()),
            t0..x_end,
            lo..hi,
        )
        .map_err(e)?;
        shade(&mut chart, &figure.faults, &figure.alarms, (lo, hi)).map_err(e)?;
        residual(&mut chart, &figure.time_s, trace, t0, t1).map_err(e)?;
        legend(&mut chart).map_err(e)?;
    }
    Ok(())
}

type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn new_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<Chart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let span = y.end - y.start;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (SANS, 17))
        .margin(10)
        .x_label_area_size(34)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc("physics time, s")
        .y_label_formatter(&|v| tick(*v, span))
        .x_label_formatter(&|v| tick(*v, 70.0))
        .label_style((SANS, 13))
        .axis_desc_style((SANS, 13))
        .x_labels(14)
        .y_labels(7)
        .light_line_style(RGBColor(245, 245, 245))
        .draw()?;
    Ok(chart)
}

fn shade<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    faults: &[Interval],
    alarms: &[Interval],
    (lo, hi): (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let x = chart.x_range();
    for (intervals, colour, alpha, label, line, ink) in [
        (
            faults,
            FAULT,
            0.25,
            "fault (true window)",
            0,
            RGBColor(176, 84, 0),
        ),
        (alarms, ALARM, 0.2, "alarm", 1, ALARM),
    ] {
        let shown = intervals.iter().filter_map(|i| {
            let (start, end) = (i.start.max(x.start), i.end.min(x.end));
            (start < end)
                .then(|| Rectangle::new([(start, lo), (end, hi)], colour.mix(alpha).filled()))
        });
        let series = chart.draw_series(shown)?;
        if !intervals.is_empty() {
            series.label(label).legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 20, y + 5)], colour.mix(alpha).filled())
            });
        }
        // each interval named at its start, inside the plot's top: faults on the first line,
        // alarms on the second (`gps-glitch`, `alarm gps`)
        let text = (SANS, 12).into_font().color(&ink);
        chart.draw_series(intervals.iter().filter(|i| x.contains(&i.start)).map(|i| {
            EmptyElement::at((i.start, hi))
                + Text::new(i.label.clone(), (3, 2 + 14 * line), text.clone())
        }))?;
    }
    Ok(())
}

fn residual<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    time_s: &[f64],
    trace: &Trace,
    t0: f64,
    t1: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    if let Some([low, high]) = trace.band {
        for (k, v) in [low, high].into_iter().enumerate() {
            let series = chart.draw_series(DashedLineSeries::new(
                [(t0, v), (t1, v)],
                8,
                5,
                BAND.stroke_width(1),
            ))?;
            if k == 0 {
                series
                    .label("alarm band")
                    .legend(|(x, y)| DashedPathElement::new([(x, y), (x + 20, y)], 6, 4, BAND));
            }
        }
    }
    chart
        .draw_series(LineSeries::new(
            envelope(time_s, &trace.residual, t0, t1),
            RESIDUAL,
        ))?
        .label("residual")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RESIDUAL));
    Ok(())
}

fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((SANS, 13))
        .background_style(WHITE.mix(0.8))
        .border_style(RGBColor(200, 200, 200))
        .draw()
}

/// How far past the data's end the plots run, as a share of its length: room for the legend.
const LEGEND_ROOM: f64 = 0.28;

/// A tick's label for an axis spanning `span` (seven labels): as many decimals as the step
/// between labels needs (six at most), and never `-0`.
fn tick(v: f64, span: f64) -> String {
    let step = span.abs().max(1e-12) / 7.0;
    let decimals = (-step.log10().floor()).clamp(0.0, 6.0) as usize;
    let text = format!("{v:.decimals$}");
    match text.strip_prefix('-') {
        Some(unsigned) if unsigned.chars().all(|c| c == '0' || c == '.') => unsigned.to_owned(),
        _ => text,
    }
}

/// The y range of `values` (and of `band`), with a margin.
fn range(values: impl Iterator<Item = f64>, band: Option<[f64; 2]>) -> (f64, f64) {
    let (mut lo, mut hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if let Some([a, b]) = band {
        (lo, hi) = (lo.min(a), hi.max(b));
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.06).max(1e-9 + hi.abs().max(lo.abs()) * 1e-6);
    (lo - pad, hi + pad)
}

/// Columns an envelope is computed over: more than the plot's pixels.
const COLUMNS: usize = 2000;

/// The samples as their envelope: per column of time, the minimum and the maximum in the order
/// they came, so that a one-frame spike is drawn however many frames a pixel covers.
pub fn envelope(time_s: &[f64], values: &[f64], t0: f64, t1: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(2 * COLUMNS);
    let mut column = usize::MAX;
    let mut extremes: Option<((f64, f64), (f64, f64))> = None;
    let flush = |out: &mut Vec<(f64, f64)>, e: Option<((f64, f64), (f64, f64))>| {
        if let Some((min, max)) = e {
            if min.0 <= max.0 {
                out.extend([min, max]);
            } else {
                out.extend([max, min]);
            }
        }
    };
    for (&t, &v) in time_s.iter().zip(values) {
        if !v.is_finite() {
            continue;
        }
        let c = (((t - t0) / (t1 - t0)) * COLUMNS as f64) as usize;
        if c != column {
            flush(&mut out, extremes.take());
            column = c;
        }
        extremes = Some(match extremes {
            None => ((t, v), (t, v)),
            Some((min, max)) => (
                if v < min.1 { (t, v) } else { min },
                if v > max.1 { (t, v) } else { max },
            ),
        });
    }
    flush(&mut out, extremes);
    out.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::tick;

    #[test]
    fn ticks_carry_the_decimals_their_step_needs_and_no_negative_zero() {
        assert_eq!(tick(60.0, 90.0), "60");
        assert_eq!(tick(-0.2, 4.0), "-0.2");
        assert_eq!(tick(-0.0001, 4.0), "0.0");
        assert_eq!(tick(-0.0, 90.0), "0");
        assert_eq!(tick(0.0035, 0.02), "0.004");
        assert_eq!(tick(1e-9, 1e-9), "0.000000");
    }
}
