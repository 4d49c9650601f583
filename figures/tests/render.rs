//! The figures as a reader sees them: a PNG of the expected size, where the residual's trace,
//! its alarm band and the shaded fault window sit where the data puts them.

use figures::render::{BAND, ESTIMATE, FAULT, MEASUREMENT, RESIDUAL, ROW, TITLE, WIDTH};
use figures::{Format, Interval, figures, render};
use observer::output::Output;
use recording::residuals_csv::{Channel, Recording};

/// 10 s at 100 Hz: gps_n reads a sine; its residual is 0 but for a step to 1 from 6 s to 8 s.
fn recording() -> Recording {
    let time_s: Vec<f64> = (0..1000).map(|k| f64::from(k) * 0.01).collect();
    let y = time_s.iter().map(|t| 3.0 * (t * 0.7).sin()).collect();
    let r = time_s
        .iter()
        .map(|&t| if (6.0..8.0).contains(&t) { 1.0 } else { 0.0 })
        .collect();
    Recording {
        name: "synthetic".into(),
        time_s,
        channels: vec![Channel {
            channel: Output::GpsN,
            y,
            r,
        }],
        alarms: vec![Interval {
            label: "alarm gps".into(),
            start: 6.05,
            end: 8.0,
        }],
    }
}

struct Image {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Image {
    fn open(path: &std::path::Path) -> Image {
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        Image {
            width: info.width as usize,
            height: info.height as usize,
            rgb: buf[..info.buffer_size()].to_vec(),
        }
    }

    fn is(&self, x: usize, y: usize, c: [u8; 3], tolerance: u8) -> bool {
        let i = 3 * (y * self.width + x);
        (0..3).all(|k| self.rgb[i + k].abs_diff(c[k]) <= tolerance)
    }

    /// The pixels of colour `c` in columns `xs`, as (x, y).
    fn find(&self, xs: std::ops::Range<usize>, c: [u8; 3], tolerance: u8) -> Vec<(usize, usize)> {
        xs.flat_map(|x| (0..self.height).map(move |y| (x, y)))
            .filter(|&(x, y)| self.is(x, y, c, tolerance))
            .collect()
    }
}

fn rgb(c: plotters::style::RGBColor) -> [u8; 3] {
    [c.0, c.1, c.2]
}

/// `c` at `alpha` over white.
fn over_white(c: plotters::style::RGBColor, alpha: f64) -> [u8; 3] {
    rgb(c).map(|v| (f64::from(v) * alpha + 255.0 * (1.0 - alpha)).round() as u8)
}

fn median(mut v: Vec<usize>) -> f64 {
    v.sort_unstable();
    v[v.len() / 2] as f64
}

#[test]
fn the_residual_band_and_windows_are_drawn_where_the_data_says() {
    let faults = [Interval {
        label: "gps glitch".into(),
        start: 6.0,
        end: 8.0,
    }];
    let all = figures(&recording(), |_| Some([-0.5, 0.5]), &faults);
    assert_eq!(all.len(), 1, "gps_n alone: the position figure");
    let dir = tempfile::tempdir().unwrap();
    let path = render(&all[0], dir.path(), Format::Png).unwrap();
    assert_eq!(path.file_name().unwrap(), "position.png");
    if let Ok(keep) = std::env::var("FIGURES_KEEP") {
        std::fs::copy(&path, keep).unwrap();
    }
    let image = Image::open(&path);
    assert_eq!(
        (image.width, image.height),
        (WIDTH as usize, (TITLE + ROW) as usize)
    );

    // the right half holds the residual: its trace spans the run, so its ends map the time axis
    let half = image.width / 2;
    let trace = image.find(half..image.width, rgb(RESIDUAL), 0);
    assert!(trace.len() > 200, "the residual is drawn");
    // its columns from the first on, as far as they run without a gap: the legend's sample of
    // it stands apart, past the data's end
    let mut columns: Vec<usize> = trace.iter().map(|p| p.0).collect();
    columns.sort_unstable();
    columns.dedup();
    let run_end = columns
        .windows(2)
        .position(|w| w[1] - w[0] > 2)
        .map_or(columns.len() - 1, |k| k);
    assert!(
        run_end + 1 < columns.len(),
        "the legend's sample stands past the data"
    );
    let (x0, x1) = (columns[0] as f64, columns[run_end] as f64);
    let column = |t: f64| (x0 + (x1 - x0) * t / 9.99) as usize;
    let rows_at = |t0: f64, t1: f64| {
        trace
            .iter()
            .filter(|p| (column(t0)..column(t1)).contains(&p.0))
            .map(|p| p.1)
            .collect::<Vec<_>>()
    };
    let (zero, one) = (median(rows_at(2.0, 4.0)), median(rows_at(6.5, 7.5)));
    assert!(one < zero, "the step up is drawn higher");
    // the dashed band: its two lines, at -0.5 and 0.5, are half the step away from zero
    let band: Vec<usize> = image
        .find(column(1.0)..column(5.0), rgb(BAND), 0)
        .into_iter()
        .map(|p| p.1)
        .collect();
    let upper = band
        .iter()
        .filter(|&&y| (y as f64) < zero)
        .map(|&y| y as f64)
        .fold(f64::NAN, f64::max);
    let lower = band
        .iter()
        .filter(|&&y| (y as f64) > zero)
        .map(|&y| y as f64)
        .fold(f64::NAN, f64::min);
    let (step, half_up, half_down) = (zero - one, zero - upper, lower - zero);
    for (name, got) in [("upper", half_up), ("lower", half_down)] {
        assert!(
            (got / step - 0.5).abs() < 0.05,
            "the {name} band line is {got} px from zero, against a step of {step} px"
        );
    }
    // the fault's window is shaded from 6 to 8 s, under the alarm that follows it; nothing before
    let fault = over_white(FAULT, 0.25);
    let shaded_before = image.find(column(2.0)..column(5.5), fault, 3).len();
    let shaded_in = image.find(column(6.0)..column(6.05), fault, 3).len();
    assert_eq!(shaded_before, 0);
    assert!(
        shaded_in > 50,
        "the fault's first 50 ms are shaded: {shaded_in} pixels"
    );

    // the left half: measurement and estimate are both drawn
    assert!(image.find(0..half, rgb(MEASUREMENT), 0).len() > 200);
    assert!(image.find(0..half, rgb(ESTIMATE), 0).len() > 200);
}

#[test]
fn svg_figures_are_written_and_a_spike_survives_the_envelope() {
    let dir = tempfile::tempdir().unwrap();
    let all = figures(&recording(), |_| None, &[]);
    let path = render(&all[0], dir.path(), Format::Svg).unwrap();
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("gps_n residual (m)"));
    // 100 000 samples into 2000 columns, one spike among them
    let t: Vec<f64> = (0..100_000).map(|k| f64::from(k) * 1e-3).collect();
    let mut v = vec![0.0; t.len()];
    v[54_321] = 7.0;
    let e = figures::render::envelope(&t, &v, 0.0, 100.0);
    assert!(e.len() <= 4000);
    assert_eq!(e.iter().filter(|p| p.1 == 7.0).count(), 1);
    assert!(e.iter().any(|p| p == &(54.321, 7.0)));
}

#[test]
fn a_sharp_turn_of_the_wide_measurement_line_stays_inside_its_plot() {
    // 140 s at 1200 Hz, gps_n noisy about 0 but for a dip to -1 and back within 0.1 s at 36 s
    // (as a gyro reads a sharp manoeuvre): the envelope of the noise zigzags, and the wide line
    // turns sharply at the dip's bottom (drawn as one polyline, its mitred join there shot 50 px
    // below it, past the plot's axis)
    let time_s: Vec<f64> = (0..168_000).map(|k| f64::from(k) / 1200.0).collect();
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let y: Vec<f64> = time_s
        .iter()
        .map(|&t| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let noise = 0.02 * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
            noise - (1.0 - ((t - 36.05) / 0.05).abs()).max(0.0)
        })
        .collect();
    let r = vec![0.0; y.len()];
    let run = Recording {
        name: "dip".into(),
        time_s,
        channels: vec![Channel {
            channel: Output::GpsN,
            y,
            r,
        }],
        alarms: Vec::new(),
    };
    let all = figures(&run, |_| None, &[]);
    let dir = tempfile::tempdir().unwrap();
    let image = Image::open(&render(&all[0], dir.path(), Format::Png).unwrap());
    let half = image.width / 2;
    // the thin estimate reaches the sample's depth at the spike's column
    let (x, estimate) = image
        .find(0..half, rgb(ESTIMATE), 0)
        .into_iter()
        .max_by_key(|p| p.1)
        .unwrap();
    // the wide measurement under it no further than its own width, in the columns about it
    let measurement = image
        .find(x - 4..x + 5, rgb(MEASUREMENT), 0)
        .iter()
        .map(|p| p.1)
        .max()
        .unwrap();
    assert!(
        measurement <= estimate + 3,
        "the measurement's line reaches row {measurement}, the estimate's {estimate}"
    );
}
