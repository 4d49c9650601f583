//! The alarms of one flight against its faults' true windows: when each rose and cleared, its
//! delay, whether it named the right class or was false, and each fault no alarm answered (what
//! the demo prints).

use simulator::scenario::{Fault, FaultKind, Scenario};
use wire::Alarm;

use crate::flights::CASES;

/// One alarm's interval in a flight, s of flight time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlarmInterval {
    /// The class.
    pub class: Alarm,
    /// When it rose.
    pub raised_s: f64,
    /// When it cleared (none: it stood at the flight's end).
    pub cleared_s: Option<f64>,
}

/// The alarm intervals of a flight, from its residuals' `alarms`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AlarmLog {
    intervals: Vec<AlarmInterval>,
    standing: u64,
}

impl AlarmLog {
    /// Takes one residual's alarms at flight time `time_s`.
    pub fn add(&mut self, time_s: f64, alarms: u64) {
        if alarms == self.standing {
            return;
        }
        for class in Alarm::in_bits(self.standing & !alarms) {
            if let Some(open) = self
                .intervals
                .iter_mut()
                .rev()
                .find(|i| i.class == class && i.cleared_s.is_none())
            {
                open.cleared_s = Some(time_s);
            }
        }
        for class in Alarm::in_bits(alarms & !self.standing) {
            self.intervals.push(AlarmInterval {
                class,
                raised_s: time_s,
                cleared_s: None,
            });
        }
        self.standing = alarms;
    }

    /// The intervals, in the order they rose.
    pub fn intervals(&self) -> &[AlarmInterval] {
        &self.intervals
    }
}

impl AlarmInterval {
    /// Whether it stood until `end_s`.
    pub fn stood_until(&self, end_s: f64) -> bool {
        self.cleared_s.is_none_or(|c| c >= end_s)
    }
}

/// The class a correct alarm names for a fault of `kind` (the campaign's table).
pub fn expected_class(kind: FaultKind) -> Alarm {
    CASES
        .iter()
        .find(|c| c.kind == kind)
        .map(|c| c.class)
        .expect("every fault kind has a case")
}

/// How long after a fault's end an alarm is still its own (the end of a step is a step too), s.
pub const AFTER_END_S: f64 = 2.0;

/// What one alarm answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Answered {
    /// The onset of fault `k` of the scenario, which acted when the alarm rose.
    Onset(usize),
    /// The end of fault `k`, within [`AFTER_END_S`] of it (the end of a step is a step too).
    End(usize),
    /// No fault: a false alarm.
    Nothing,
}

/// One alarm of a flight, judged against its faults' true windows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Judged {
    /// The alarm.
    pub alarm: AlarmInterval,
    /// What it answered.
    pub answered: Answered,
    /// Whether it named the class of the fault it answered (false for a false alarm).
    pub right_class: bool,
}

/// A flight's alarms against `scenario`'s faults: each alarm judged, and the faults (their
/// indices) that started within `flown_s` and that no alarm answered.
pub fn judge(log: &AlarmLog, scenario: &Scenario, flown_s: f64) -> (Vec<Judged>, Vec<usize>) {
    let mut answered = vec![false; scenario.fault.len()];
    let judged = log
        .intervals()
        .iter()
        .map(|&a| {
            let during =
                |f: &Fault| (f.start_s..f.end_s.unwrap_or(f64::INFINITY)).contains(&a.raised_s);
            let after = |f: &Fault| {
                f.end_s
                    .is_some_and(|end| (end..end + AFTER_END_S).contains(&a.raised_s))
            };
            let found = match scenario.fault.iter().position(during) {
                Some(k) => Answered::Onset(k),
                None => scenario
                    .fault
                    .iter()
                    .position(after)
                    .map_or(Answered::Nothing, Answered::End),
            };
            let right_class = match found {
                Answered::Onset(k) | Answered::End(k) => {
                    answered[k] = true;
                    a.class == expected_class(scenario.fault[k].kind)
                }
                Answered::Nothing => false,
            };
            Judged {
                alarm: a,
                answered: found,
                right_class,
            }
        })
        .collect();
    let missed = scenario
        .fault
        .iter()
        .enumerate()
        .filter(|(k, f)| !answered[*k] && f.start_s < flown_s)
        .map(|(k, _)| k)
        .collect();
    (judged, missed)
}

/// The verdict of a flight of `flown_s` under `scenario`, in words: each alarm against the
/// faults' true windows (its delay, whether it named the right class, or that it was false), and
/// each fault that no alarm answered.
pub fn verdict(log: &AlarmLog, scenario: &Scenario, flown_s: f64) -> String {
    let (judged, missed) = judge(log, scenario, flown_s);
    let mut lines = Vec::new();
    for j in &judged {
        let a = j.alarm;
        let cleared = a.cleared_s.map_or("stood to the end".to_owned(), |t| {
            format!("cleared {t:.3} s")
        });
        let named = |k: usize| {
            if j.right_class {
                "the right class".to_owned()
            } else {
                format!(
                    "the wrong class: the fault is {}",
                    expected_class(scenario.fault[k].kind)
                )
            }
        };
        let text = match j.answered {
            Answered::Onset(k) => {
                let f = &scenario.fault[k];
                let end = f.end_s.unwrap_or(f64::INFINITY);
                let clear = match a.cleared_s {
                    Some(t) if t < end => ", cleared while it acted".to_owned(),
                    Some(t) if end.is_finite() => {
                        format!(", cleared {:.3} s after it ended", t - end)
                    }
                    _ => String::new(),
                };
                format!(
                    "detected {:.3} s after the {} fault's onset at {:.1} s, {}{clear}",
                    a.raised_s - f.start_s,
                    f.kind.name(),
                    f.start_s,
                    named(k)
                )
            }
            Answered::End(k) => {
                let f = &scenario.fault[k];
                let end = f.end_s.unwrap_or(f64::INFINITY);
                format!(
                    "raised {:.3} s after the {} fault ended at {end:.1} s (its end is a change too), {}",
                    a.raised_s - end,
                    f.kind.name(),
                    named(k)
                )
            }
            Answered::Nothing => "a false alarm: no fault acted then".to_owned(),
        };
        lines.push(format!(
            "  alarm {} raised {:.3} s, {cleared}: {text}",
            a.class, a.raised_s
        ));
    }
    for k in missed {
        let f = &scenario.fault[k];
        lines.push(format!(
            "  the {} fault from {:.1} s raised no alarm: missed",
            f.kind.name(),
            f.start_s
        ));
    }
    if log.intervals().is_empty() && scenario.fault.is_empty() {
        lines.push(format!(
            "  no alarm rose in {flown_s:.1} s of fault-free flight"
        ));
    }
    lines.join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_verdict_judges_each_alarm_against_the_fault_window() {
        let fault = |kind| Fault {
            kind,
            value: [5.0, 0.0, 0.0],
            start_s: 60.0,
            ramp_s: 0.0,
            end_s: Some(90.0),
        };
        let mut log = AlarmLog::default();
        log.add(10.0, Alarm::Attitude.bit());
        log.add(11.0, 0);
        log.add(60.25, Alarm::Gps.bit());
        log.add(61.5, 0);
        log.add(90.1, Alarm::Gps.bit());
        log.add(91.0, 0);
        let scenario = Scenario {
            fault: vec![fault(FaultKind::GpsGlitch)],
        };
        let v = verdict(&log, &scenario, 200.0);
        assert!(
            v.contains("alarm attitude raised 10.000 s, cleared 11.000 s: a false alarm"),
            "{v}"
        );
        assert!(
            v.contains("detected 0.250 s after the gps-glitch fault's onset at 60.0 s, the right class, cleared while it acted"),
            "{v}"
        );
        assert!(
            v.contains("raised 0.100 s after the gps-glitch fault ended at 90.0 s (its end is a change too), the right class"),
            "{v}"
        );
        let swapped = Scenario {
            fault: vec![fault(FaultKind::BaroDrift)],
        };
        assert!(verdict(&log, &swapped, 200.0).contains("the wrong class: the fault is baro"));
        let quiet = verdict(&AlarmLog::default(), &scenario, 200.0);
        assert!(
            quiet.contains("the gps-glitch fault from 60.0 s raised no alarm: missed"),
            "{quiet}"
        );
        let none = verdict(&AlarmLog::default(), &Scenario::default(), 200.0);
        assert!(none.contains("no alarm rose in 200.0 s"), "{none}");
    }
}
