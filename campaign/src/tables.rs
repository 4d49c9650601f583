//! A campaign's report as Markdown tables, as DETECTION.md holds them: per fault and size the
//! detection rate, the delays and the share named right, for the detector and the autopilot-like
//! gate; the classes each names (confusion matrices); the false alarms per flight hour.

use std::collections::BTreeMap;

use wire::Alarm;

use crate::flights::{CASES, Case, SECOND_AFTER_S, SECOND_MARGIN_S};
use crate::score::{Delays, FalseAlarms, Report, Scores};

fn delays(scores: &Scores, k: usize) -> String {
    delay_cell(scores.cases[k].delay_s)
}

fn delay_cell(d: Option<Delays>) -> String {
    d.map_or("-".into(), |d| {
        format!("{:.3} / {:.3} / {:.3}", d.median, d.p95, d.max)
    })
}

/// A confusion matrix row's cells: the count per class name, in [`Alarm::ALL`] order, then the
/// missed.
fn confusion(named: &BTreeMap<&'static str, usize>) -> Vec<String> {
    Alarm::ALL
        .iter()
        .map(|c| c.name())
        .chain(["missed"])
        .map(|c| named[c].to_string())
        .collect()
}

/// The two-fault table: per pair, how the second fault was named beside the first.
fn pairs(line: &mut impl FnMut(String), scores: &Scores) {
    let fault = |c: &Case| format!("{} {} {}", c.kind.name(), c.size, c.unit);
    line(format!(
        "Two faults: the second {}-{} s after the first, while the first acts; the detector's alarms:",
        SECOND_AFTER_S.0, SECOND_AFTER_S.1
    ));
    line(String::new());
    let header: Vec<&str> = Alarm::ALL.iter().map(|c| c.name()).collect();
    line(format!(
        "| first | second | flights | first named | second named within its goal + {SECOND_MARGIN_S} s | its delay median / p95 / max, s | first alarm within 5 s of the second: {} / missed |",
        header.join(" / ")
    ));
    line("| --- | --- | --- | --- | --- | --- | --- |".into());
    for p in &scores.pairs {
        let named = confusion(&p.named);
        line(format!(
            "| {} | {} (goal {:.2} s) | {} | {:.0} % | {:.0} % | {} | {} |",
            fault(&p.first),
            fault(&p.second),
            p.pair.second_goal_s() - SECOND_MARGIN_S,
            p.flights,
            100.0 * p.first_named as f64 / p.flights.max(1) as f64,
            100.0 * p.second_rate,
            delay_cell(p.delay_s),
            named.join(" / ")
        ));
    }
    line(String::new());
}

/// The report as Markdown tables: a campaign of `per_case` faulty flights per case from seed
/// `seed` (what the first line says).
pub fn markdown(report: &Report, seed: u64, per_case: usize) -> String {
    let mut out = String::new();
    let mut line = |s: String| {
        out.push_str(&s);
        out.push('\n');
    };
    line(format!(
        "{} flights (seed {}, {}): {} fault-free, {} per fault and size, {} with two faults; {:.1} h of fault-free flight tested; {} faulty flight(s) landed before their window ended; the model said not to fit in {}",
        report.flights,
        seed,
        report.range.describe(),
        report.fault_free_flights,
        per_case,
        report.pair_flights,
        report.fault_free_hours,
        report.not_flown_through,
        report.misfits
    ));
    line(String::new());
    line("| fault | size | flights | detected within 5 s | delay median / p95 / max, s | named right | stood while it acted | another class raised while it acted | gate: detected | gate: delay median / p95 / max, s | gate: named right |".into());
    line("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |".into());
    for (k, case) in CASES.iter().enumerate() {
        let (d, g) = (&report.detector.cases[k], &report.gate.cases[k]);
        line(format!(
            "| {} | {} {} | {} | {:.1} % | {} | {:.1} % | {:.1} % | {} | {:.1} % | {} | {:.1} % |",
            case.kind.name(),
            case.size,
            case.unit,
            d.flights,
            100.0 * d.detection_rate,
            delays(&report.detector, k),
            100.0 * d.isolation_rate,
            100.0 * d.stood_rate,
            d.other_alarms,
            100.0 * g.detection_rate,
            delays(&report.gate, k),
            100.0 * g.isolation_rate,
        ));
    }
    line(String::new());
    for (name, scores) in [("detector", &report.detector), ("gate", &report.gate)] {
        line(format!(
            "Classes named by the {name}'s first alarm within 5 s (rows: the fault injected):"
        ));
        line(String::new());
        let header: Vec<&str> = Alarm::ALL.iter().map(|c| c.name()).collect();
        line(format!(
            "| fault | size | {} | missed |",
            header.join(" | ")
        ));
        line(format!(
            "| --- | --- |{}",
            " --- |".repeat(header.len() + 1)
        ));
        for s in &scores.cases {
            let cells = confusion(&s.named);
            line(format!(
                "| {} | {} {} | {} |",
                s.case.kind.name(),
                s.case.size,
                s.case.unit,
                cells.join(" | ")
            ));
        }
        line(String::new());
    }
    if report.pair_flights > 0 {
        pairs(&mut line, &report.detector);
    }
    line(format!(
        "False alarms in {:.1} h of fault-free flight, per flight hour (count; 95 % interval):",
        report.fault_free_hours
    ));
    line(String::new());
    let header: Vec<&str> = Alarm::ALL.iter().map(|c| c.name()).collect();
    line(format!("| | all | {} |", header.join(" | ")));
    line(format!("| --- | --- |{}", " --- |".repeat(header.len())));
    let by_class = |f: &dyn Fn(&FalseAlarms) -> String, scores: &Scores| {
        let cells: Vec<String> = header
            .iter()
            .map(|c| f(&scores.false_alarms_by_class[c]))
            .collect();
        format!("{} | {}", f(&scores.false_alarms), cells.join(" | "))
    };
    let measured = |f: &FalseAlarms| {
        let [low, high] = f.interval_95;
        format!("{:.2} ({}; {low:.2}-{high:.2})", f.per_hour, f.count)
    };
    for (name, scores) in [("detector", &report.detector), ("gate", &report.gate)] {
        line(format!("| {name} | {} |", by_class(&measured, scores)));
    }
    if report.detector.false_alarms.predicted.is_some() {
        let predicted = |f: &FalseAlarms| match (f.predicted, f.as_predicted) {
            (Some([low, fit, high]), Some(held)) => format!(
                "{fit:.3} ({low:.3}-{high:.3}) {}",
                if held { "held" } else { "**not held**" }
            ),
            _ => "-".into(),
        };
        line(format!(
            "| detector, as calibrated (fit; 95 % interval; whether the count is one it allows) | {} |",
            by_class(&predicted, &report.detector)
        ));
    }
    out
}
