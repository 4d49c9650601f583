//! What the service measures: per-frame compute time, end-to-end latency (frame published to
//! residual published), SITL's round trip as its shim reports it, re-linearisation time, deadline
//! misses, and the frames refused or lost.
//! Recording a frame touches only preallocated histograms and counters.

use std::fmt::Write as _;

use hdrhistogram::Histogram;
use wire::{Alarm, RejectReason, Residual, Status};

/// Longest duration a histogram holds, ns (longer values are recorded as this).
const HIGHEST_NS: u64 = 60_000_000_000;
const REASONS: usize = RejectReason::COUNT;

/// Histograms and counters of one run.
#[derive(Debug, Clone)]
pub struct Timing {
    compute: Histogram<u64>,
    latency: Histogram<u64>,
    round_trip: Histogram<u64>,
    relinearise: Histogram<u64>,
    /// Frames processed, whatever their status.
    pub frames: u64,
    /// Frames refused.
    pub rejected: u64,
    /// Frames that re-initialised the observer.
    pub reinitialised: u64,
    /// Frames refused, by reason.
    pub rejected_by: [u64; REASONS],
    /// Frames that re-initialised the observer, by reason.
    pub reinitialised_by: [u64; REASONS],
    /// Frames that never arrived (gaps in `frame_count`).
    pub lost: u64,
    /// Residuals published later than their frame's deadline.
    pub deadline_misses: u64,
    /// Re-linearisations done.
    pub relinearisations: u64,
    /// Re-linearisations whose placement failed.
    pub relinearisation_failures: u64,
    /// Frames the service read on the CPU that published them (SITL's).
    pub on_sitl_cpu: u64,
    /// Alarms raised, per class (`Alarm::ALL` order).
    pub alarms_raised: [u64; Alarm::COUNT],
    /// Alarms cleared, per class.
    pub alarms_cleared: [u64; Alarm::COUNT],
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, HIGHEST_NS, 3).expect("static histogram bounds are valid")
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            compute: histogram(),
            latency: histogram(),
            round_trip: histogram(),
            relinearise: histogram(),
            frames: 0,
            rejected: 0,
            reinitialised: 0,
            rejected_by: [0; REASONS],
            reinitialised_by: [0; REASONS],
            lost: 0,
            deadline_misses: 0,
            on_sitl_cpu: 0,
            alarms_raised: [0; Alarm::COUNT],
            alarms_cleared: [0; Alarm::COUNT],
            relinearisations: 0,
            relinearisation_failures: 0,
        }
    }
}

impl Timing {
    /// Counts a frame's alarm raise and clear.
    pub fn record_decision(&mut self, decision: &observer::detection::detector::Decision) {
        if let Some(c) = decision.raised {
            self.alarms_raised[c.index()] += 1;
        }
        for c in Alarm::in_bits(decision.cleared) {
            self.alarms_cleared[c.index()] += 1;
        }
    }

    /// The alarms raised and cleared, per class: `raised 2 (gps 1, baro 1), cleared 1 (gps 1)`.
    pub fn alarms(&self) -> String {
        let per_class = |counts: &[u64; Alarm::COUNT]| {
            let total: u64 = counts.iter().sum();
            let named: Vec<String> = Alarm::ALL
                .iter()
                .zip(counts)
                .filter(|(_, n)| **n > 0)
                .map(|(c, n)| format!("{c} {n}"))
                .collect();
            if named.is_empty() {
                total.to_string()
            } else {
                format!("{total} ({})", named.join(", "))
            }
        };
        format!(
            "raised {}, cleared {}",
            per_class(&self.alarms_raised),
            per_class(&self.alarms_cleared)
        )
    }

    /// Records one processed frame: its residual, the frames lost before it, its compute
    /// time, the round trip its shim reported, and, when the frame carried a publish stamp, its
    /// latency and deadline (ns).
    pub fn record_frame(
        &mut self,
        residual: &Residual,
        lost: u32,
        compute_ns: u64,
        latency: Option<(u64, u64)>,
    ) {
        self.frames += 1;
        self.lost += u64::from(lost);
        let by_reason = match residual.status() {
            Some(Status::Rejected) => {
                self.rejected += 1;
                Some(&mut self.rejected_by)
            }
            Some(Status::Reinitialised) => {
                self.reinitialised += 1;
                Some(&mut self.reinitialised_by)
            }
            _ => None,
        };
        if let Some(count) = by_reason.and_then(|counts| counts.get_mut(residual.reason as usize)) {
            *count += 1;
        }
        self.compute.saturating_record(compute_ns.max(1));
        if residual.round_trip_ns > 0 {
            self.round_trip.saturating_record(residual.round_trip_ns);
        }
        if let Some((latency_ns, deadline_ns)) = latency {
            self.record_latency(latency_ns, deadline_ns);
        }
    }

    /// Records one latency (ns) against its deadline (ns; 0: none).
    pub fn record_latency(&mut self, latency_ns: u64, deadline_ns: u64) {
        self.latency.saturating_record(latency_ns.max(1));
        if deadline_ns > 0 && latency_ns > deadline_ns {
            self.deadline_misses += 1;
        }
    }

    /// Records a re-linearisation that took `ns`.
    pub fn record_relinearisation(&mut self, ns: u64, succeeded: bool) {
        self.relinearise.saturating_record(ns.max(1));
        if succeeded {
            self.relinearisations += 1;
        } else {
            self.relinearisation_failures += 1;
        }
    }

    /// The quantiles of the compute-time histogram.
    pub fn compute(&self) -> Quantiles {
        Quantiles::of(&self.compute)
    }

    /// The quantiles of the latency histogram.
    pub fn latency(&self) -> Quantiles {
        Quantiles::of(&self.latency)
    }

    /// The quantiles of SITL's round trips, as the shims reported them (none: no shim timed one).
    pub fn round_trip(&self) -> Quantiles {
        Quantiles::of(&self.round_trip)
    }

    /// The quantiles of the re-linearisation-time histogram.
    pub fn relinearise(&self) -> Quantiles {
        Quantiles::of(&self.relinearise)
    }

    /// One line for the periodic log.
    pub fn summary(&self) -> String {
        let mut line = format!(
            "frames {} rejected {} reinitialised {} lost {} deadline misses {} | compute {} | latency {}",
            self.frames,
            self.rejected,
            self.reinitialised,
            self.lost,
            self.deadline_misses,
            self.compute().short(),
            self.latency().short(),
        );
        let round_trip = self.round_trip();
        if round_trip.count > 0 {
            let _ = write!(line, " | sitl round trip {}", round_trip.short());
        }
        line
    }

    /// The report printed at exit, one `key: value` line each.
    pub fn report(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "frames: {}", self.frames);
        let reasons = |s: &mut String, counts: &[u64; REASONS]| {
            for (reason, &count) in RejectReason::ALL.iter().zip(counts) {
                if count > 0 && *reason != RejectReason::None {
                    let _ = writeln!(s, "  {}: {count}", reason.name());
                }
            }
        };
        let _ = writeln!(s, "rejected: {}", self.rejected);
        reasons(&mut s, &self.rejected_by);
        let _ = writeln!(s, "reinitialised: {}", self.reinitialised);
        reasons(&mut s, &self.reinitialised_by);
        let _ = writeln!(s, "lost: {}", self.lost);
        let _ = writeln!(s, "deadline misses: {}", self.deadline_misses);
        let _ = writeln!(s, "frames on sitl's cpu: {}", self.on_sitl_cpu);
        let _ = writeln!(s, "alarms: {}", self.alarms());
        let _ = writeln!(s, "compute: {}", self.compute().long());
        let _ = writeln!(s, "latency: {}", self.latency().long());
        let _ = writeln!(s, "sitl round trip: {}", self.round_trip().long());
        let _ = writeln!(
            s,
            "relinearisations: {} (failed {}), each {}",
            self.relinearisations,
            self.relinearisation_failures,
            self.relinearise().long()
        );
        s
    }
}

/// Quantiles of one histogram, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Quantiles {
    /// Values recorded.
    pub count: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest value.
    pub max: u64,
}

impl Quantiles {
    fn of(h: &Histogram<u64>) -> Quantiles {
        Quantiles {
            count: h.len(),
            p50: h.value_at_quantile(0.5),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
        }
    }

    fn short(&self) -> String {
        if self.count == 0 {
            return "none".to_owned();
        }
        format!(
            "p50 {} p99 {} max {}",
            us(self.p50),
            us(self.p99),
            us(self.max)
        )
    }

    fn long(&self) -> String {
        if self.count == 0 {
            return "none".to_owned();
        }
        format!(
            "p50 {} p99 {} p99.9 {} max {}",
            us(self.p50),
            us(self.p99),
            us(self.p999),
            us(self.max)
        )
    }
}

/// A duration in ns, shown in us.
fn us(ns: u64) -> String {
    format!("{:.1} us", ns as f64 / 1000.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_quantiles_follow_the_records() {
        let mut t = Timing::default();
        let mut r = Residual::pending(0, 1, 10);
        r.status = Status::Ok as u32;
        assert!(t.report().contains("sitl round trip: none\n"));
        for i in 1..=1000u64 {
            r.round_trip_ns = if i % 2 == 0 { i * 3000 } else { 0 };
            t.record_frame(&r, 0, i * 1000, Some((i * 2000, 1_500_000)));
        }
        // the frames whose shim reported none are not counted as round trips of 0
        let trip = t.round_trip();
        assert_eq!(trip.count, 500);
        assert!((1_497_000..=1_503_000).contains(&trip.p50), "{trip:?}");
        r.status = Status::Rejected as u32;
        r.reason = RejectReason::PwmOutOfRange as u32;
        t.record_frame(&r, 3, 1000, None);
        assert_eq!((t.frames, t.rejected, t.lost), (1001, 1, 3));
        assert_eq!(t.rejected_by[RejectReason::PwmOutOfRange as usize], 1);
        // latencies 2 us .. 2000 us against a 1500 us deadline: 250 misses
        assert_eq!(t.deadline_misses, 250);
        let c = t.compute();
        assert!((499_000..=501_000).contains(&c.p50), "{c:?}");
        assert!(t.latency().max >= 1_999_000);
        assert!(t.report().contains("pwm-out-of-range: 1"), "{}", t.report());
        // every reason is counted, the last one too (a GPS without its fix yet), each under its
        // status
        r.reason = RejectReason::SensorMissing as u32;
        t.record_frame(&r, 0, 1000, None);
        (r.status, r.reason) = (
            Status::Reinitialised as u32,
            RejectReason::TimeBackwards as u32,
        );
        t.record_frame(&r, 0, 1000, None);
        let report = t.report();
        assert!(
            report.contains(
                "rejected: 2\n  pwm-out-of-range: 1\n  sensor-missing: 1\nreinitialised: 1\n  time-backwards: 1\n"
            ),
            "{report}"
        );
    }
}
