//! A campaign's report as Markdown tables, as DETECTION.md holds them: per fault and size the
//! detection rate, the delays and the share named right, for the detector and the autopilot-like
//! gate; the classes each names (confusion matrices); the false alarms per flight hour.

use wire::Alarm;

use crate::flights::CASES;
use crate::score::{FalseAlarms, Report, Scores};

fn delays(scores: &Scores, k: usize) -> String {
    scores.cases[k].delay_s.map_or("-".into(), |d| {
        format!("{:.3} / {:.3} / {:.3}", d.median, d.p95, d.max)
    })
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
        "{} flights (seed {}, {}): {} fault-free, {} per fault and size; {:.1} h of fault-free flight tested; {} faulty flight(s) landed before their window ended; the model said not to fit in {}",
        report.flights,
        seed,
        report.range.describe(),
        report.fault_free_flights,
        per_case,
        report.fault_free_hours,
        report.not_flown_through,
        report.misfits
    ));
    line(String::new());
    line("| fault | size | flights | detected within 5 s | delay median / p95 / max, s | named right | stood while it acted | gate: detected | gate: delay median / p95 / max, s | gate: named right |".into());
    line("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |".into());
    for (k, case) in CASES.iter().enumerate() {
        let (d, g) = (&report.detector.cases[k], &report.gate.cases[k]);
        line(format!(
            "| {} | {} {} | {} | {:.1} % | {} | {:.1} % | {:.1} % | {:.1} % | {} | {:.1} % |",
            case.kind.name(),
            case.size,
            case.unit,
            d.flights,
            100.0 * d.detection_rate,
            delays(&report.detector, k),
            100.0 * d.isolation_rate,
            100.0 * d.stood_rate,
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
            let cells: Vec<String> = header
                .iter()
                .chain(&["missed"])
                .map(|c| s.named[c].to_string())
                .collect();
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
