//! Scoring a campaign: per fault and size the detection rate within [`DETECTION_WINDOW_S`] of
//! onset, the delays, the classes named; the false alarms per flight hour in fault-free flight
//! with their 95 % interval, beside the rates the calibration predicted.

use std::collections::BTreeMap;

use serde::Serialize;
use wire::Alarm;

use observer::detection::settings::Promise;
use observer::model_fit::Misfit;

use crate::flights::{CASES, Case, FAULT_S, FlightSpec, PAIRS, Pair, SeedRange};
use crate::verdict::AlarmLog;

/// An alarm raised later than this after onset counts as a missed detection, s.
pub const DETECTION_WINDOW_S: f64 = 5.0;

/// What became of one flight.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightOutcome {
    /// The flight.
    pub spec: FlightSpec,
    /// Seconds of flight without a fault during which the tests ran (airborne, warmed up).
    pub fault_free_s: f64,
    /// The detector's alarms.
    pub detector: AlarmLog,
    /// The autopilot-like gate's alarms.
    pub gate: AlarmLog,
    /// Whether the vehicle was still flying when the fault's detection window ended.
    pub flown_through: bool,
    /// What the model-fit check said the model gets wrong, if it did.
    pub misfit: Option<Misfit>,
}

/// Delays of the detected flights, s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Delays {
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest.
    pub max: f64,
}

/// One case's score.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseScore {
    /// The fault and size.
    pub case: Case,
    /// Flights flown through the detection window.
    pub flights: usize,
    /// Flights with an alarm raised within the window.
    pub detected: usize,
    /// `detected / flights`.
    pub detection_rate: f64,
    /// Delays from onset to the first alarm, over the detected flights (none: none detected).
    pub delay_s: Option<Delays>,
    /// The class the first alarm named, per class name, and `missed`: a confusion matrix row.
    pub named: BTreeMap<&'static str, usize>,
    /// Share of the detected flights whose first alarm named the right class.
    pub isolation_rate: f64,
    /// Flights whose first alarm named the right class and stood until the fault ended.
    pub stood: usize,
    /// `stood / flights`.
    pub stood_rate: f64,
    /// Flights in which, while the fault acted, an alarm of another class than the first's
    /// rose: a second alarm that no second fault caused.
    pub other_alarms: usize,
}

/// One two-fault case's score: how the second fault was named beside the first.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairScore {
    /// The two faults, in their order.
    pub pair: Pair,
    /// The first fault's case.
    pub first: Case,
    /// The second's.
    pub second: Case,
    /// Flights flown through the second's detection window.
    pub flights: usize,
    /// Flights whose first alarm after the first onset named the first fault's class.
    pub first_named: usize,
    /// Flights in which an alarm of the second's class rose within [`Pair::second_goal_s`] of
    /// its onset.
    pub second_named: usize,
    /// `second_named / flights`.
    pub second_rate: f64,
    /// Delays from the second's onset to its class's alarm, over the flights that named it
    /// within [`DETECTION_WINDOW_S`].
    pub delay_s: Option<Delays>,
    /// The class of the first alarm raised within [`DETECTION_WINDOW_S`] of the second's onset,
    /// per class name, and `missed`.
    pub named: BTreeMap<&'static str, usize>,
}

/// False alarms in fault-free flight, of one class or all.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FalseAlarms {
    /// Alarms raised.
    pub count: usize,
    /// Per flight hour.
    pub per_hour: f64,
    /// Hours of fault-free flight behind the rate.
    pub hours: f64,
    /// The rate's two-sided 95 % interval, per flight hour (Poisson, Garwood 1936).
    pub interval_95: [f64; 2],
    /// The calibration's predicted rate per hour, `[low, fit, high]`, when it made a promise.
    pub predicted: Option<[f64; 3]>,
    /// Whether the count is one the prediction allows: within the 95 % range of a Poisson count
    /// over these hours at a rate in the predicted interval.
    pub as_predicted: Option<bool>,
}

impl FalseAlarms {
    /// `count` alarms in `hours`, against the rate `predicted` per hour, if any.
    pub fn new(count: usize, hours: f64, predicted: Option<[f64; 3]>) -> FalseAlarms {
        let per = |events: f64| events / hours.max(f64::MIN_POSITIVE);
        FalseAlarms {
            count,
            per_hour: per(count as f64),
            hours,
            interval_95: [
                per(poisson_lower(count, 0.025)),
                per(poisson_upper(count, 0.025)),
            ],
            predicted,
            as_predicted: predicted.map(|[low, _, high]| {
                (poisson_quantile(low * hours, 0.025)..=poisson_quantile(high * hours, 0.975))
                    .contains(&count)
            }),
        }
    }
}

/// One detector's scores over a campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scores {
    /// Per case, in [`CASES`] order.
    pub cases: Vec<CaseScore>,
    /// False alarms of all classes.
    pub false_alarms: FalseAlarms,
    /// False alarms per class name.
    pub false_alarms_by_class: BTreeMap<&'static str, FalseAlarms>,
    /// Per two-fault case, in [`PAIRS`] order.
    pub pairs: Vec<PairScore>,
}

/// A campaign's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The seed range the flights come from.
    pub range: SeedRange,
    /// Flights flown.
    pub flights: usize,
    /// Fault-free flights (flown to their landing).
    pub fault_free_flights: usize,
    /// Two-fault flights.
    pub pair_flights: usize,
    /// Hours of fault-free flight the tests ran in (fault-free flights, and faulty ones before
    /// their onset).
    pub fault_free_hours: f64,
    /// Faulty flights that landed before their detection window ended (not scored).
    pub not_flown_through: usize,
    /// Flights in which the model-fit check said the model does not fit the vehicle.
    pub misfits: usize,
    /// The detector.
    pub detector: Scores,
    /// The autopilot-like gate (5 sigma, 1 s).
    pub gate: Scores,
}

/// Probability of `count` events or fewer from a Poisson distribution of mean `mean`.
fn poisson_cdf(count: usize, mean: f64) -> f64 {
    let (mut term, mut sum) = ((-mean).exp(), 0.0);
    for k in 0..=count {
        if k > 0 {
            term *= mean / k as f64;
        }
        sum += term;
    }
    sum
}

/// The Poisson mean whose probability of `count` events or fewer is `tail`: the upper bound of
/// the mean after `count` events at that tail (bisection).
pub fn poisson_upper(count: usize, tail: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 10.0 + 3.0 * count as f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if poisson_cdf(count, mid) > tail {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// The Poisson mean whose probability of `count` events or more is `tail` (0 for no event).
pub fn poisson_lower(count: usize, tail: f64) -> f64 {
    if count == 0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, 10.0 + 3.0 * count as f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if 1.0 - poisson_cdf(count - 1, mid) < tail {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// The least count whose Poisson probability (of mean `mean`) of it or fewer is at least `q`.
pub fn poisson_quantile(mean: f64, q: f64) -> usize {
    (0..)
        .find(|&k| poisson_cdf(k, mean) >= q)
        .expect("a CDF reaches q")
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Scores one detector's alarms (`alarms` picks them from an outcome), against the rates
/// `promise` predicted.
pub fn score(
    outcomes: &[FlightOutcome],
    alarms: impl Fn(&FlightOutcome) -> &AlarmLog,
    promise: Option<&Promise>,
) -> Scores {
    let hours: f64 = outcomes.iter().map(|o| o.fault_free_s).sum::<f64>() / 3600.0;
    let rate = |count: usize, class: &str| {
        let predicted = promise.map(|p| p.per_hour.get(class).copied().unwrap_or([0.0; 3]));
        FalseAlarms::new(count, hours, predicted)
    };
    let mut false_by_class = BTreeMap::new();
    let mut false_total = 0;
    let mut cases: Vec<(Vec<f64>, CaseScore)> = CASES
        .iter()
        .map(|&case| {
            let named = Alarm::ALL
                .iter()
                .map(|c| (c.name(), 0))
                .chain([("missed", 0)])
                .collect();
            let score = CaseScore {
                case,
                flights: 0,
                detected: 0,
                detection_rate: 0.0,
                delay_s: None,
                named,
                isolation_rate: 0.0,
                stood: 0,
                stood_rate: 0.0,
                other_alarms: 0,
            };
            (Vec::new(), score)
        })
        .collect();
    for o in outcomes {
        let onset = o
            .spec
            .fault
            .as_ref()
            .map_or(f64::INFINITY, |(_, f)| f.start_s);
        for a in alarms(o).intervals().iter().filter(|a| a.raised_s < onset) {
            false_total += 1;
            *false_by_class.entry(a.class.name()).or_insert(0) += 1;
        }
        let Some((case, fault)) = &o.spec.fault else {
            continue;
        };
        let case = *case;
        if !o.flown_through || o.spec.second.is_some() {
            continue;
        }
        let (delays, s) = &mut cases[case];
        s.flights += 1;
        let first = alarms(o)
            .intervals()
            .iter()
            .find(|a| (onset..=onset + DETECTION_WINDOW_S).contains(&a.raised_s));
        match first {
            Some(a) => {
                s.detected += 1;
                delays.push(a.raised_s - onset);
                *s.named.get_mut(a.class.name()).expect("every class") += 1;
                let end = fault.end_s.unwrap_or(onset + FAULT_S);
                if a.class == s.case.class && a.stood_until(end) {
                    s.stood += 1;
                }
                let acting = a.raised_s..end;
                if alarms(o)
                    .intervals()
                    .iter()
                    .any(|b| b.class != a.class && acting.contains(&b.raised_s))
                {
                    s.other_alarms += 1;
                }
            }
            None => *s.named.get_mut("missed").expect("listed") += 1,
        }
    }
    let pairs = PAIRS
        .iter()
        .enumerate()
        .map(|(p, pair)| score_pair(p, *pair, outcomes.iter().map(|o| (o, alarms(o)))))
        .collect();
    let cases = cases
        .into_iter()
        .map(|(mut delays, mut s)| {
            s.detection_rate = s.detected as f64 / s.flights.max(1) as f64;
            s.isolation_rate = s.named[s.case.class.name()] as f64 / s.detected.max(1) as f64;
            s.stood_rate = s.stood as f64 / s.flights.max(1) as f64;
            s.delay_s = delays_of(std::mem::take(&mut delays));
            s
        })
        .collect();
    Scores {
        cases,
        false_alarms: rate(false_total, "all"),
        false_alarms_by_class: Alarm::ALL
            .iter()
            .map(|c| {
                let count = *false_by_class.get(c.name()).unwrap_or(&0);
                (c.name(), rate(count, c.name()))
            })
            .collect(),
        pairs,
    }
}

fn delays_of(mut delays: Vec<f64>) -> Option<Delays> {
    delays.sort_by(f64::total_cmp);
    (!delays.is_empty()).then(|| Delays {
        median: quantile(&delays, 0.5),
        p95: quantile(&delays, 0.95),
        max: delays[delays.len() - 1],
    })
}

/// Pair `p`'s score over the flights of `outcomes` (each with the alarms scored) that fly it.
fn score_pair<'a>(
    p: usize,
    pair: Pair,
    outcomes: impl Iterator<Item = (&'a FlightOutcome, &'a AlarmLog)>,
) -> PairScore {
    let (first, second) = (pair.first_case(), pair.second_case());
    let mut score = PairScore {
        pair,
        first,
        second,
        flights: 0,
        first_named: 0,
        second_named: 0,
        second_rate: 0.0,
        delay_s: None,
        named: Alarm::ALL
            .iter()
            .map(|c| (c.name(), 0))
            .chain([("missed", 0)])
            .collect(),
    };
    let mut delays = Vec::new();
    for (o, log) in outcomes {
        let (Some((_, one)), Some((q, two))) = (&o.spec.fault, &o.spec.second) else {
            continue;
        };
        if *q != p || !o.flown_through {
            continue;
        }
        score.flights += 1;
        let after = |t: f64| log.intervals().iter().filter(move |a| a.raised_s >= t);
        if after(one.start_s)
            .next()
            .is_some_and(|a| a.class == first.class && a.raised_s < two.start_s)
        {
            score.first_named += 1;
        }
        let window = two.start_s..=two.start_s + DETECTION_WINDOW_S;
        let named = after(two.start_s).find(|a| window.contains(&a.raised_s));
        *score
            .named
            .get_mut(named.map_or("missed", |a| a.class.name()))
            .expect("every class") += 1;
        if let Some(a) =
            after(two.start_s).find(|a| a.class == second.class && window.contains(&a.raised_s))
        {
            let delay = a.raised_s - two.start_s;
            delays.push(delay);
            if delay <= pair.second_goal_s() {
                score.second_named += 1;
            }
        }
    }
    score.second_rate = score.second_named as f64 / score.flights.max(1) as f64;
    score.delay_s = delays_of(delays);
    score
}

/// The report of a campaign's outcomes on the flights of `range`, the detector's false alarms
/// against what its calibration's `promise` predicted.
pub fn report(outcomes: &[FlightOutcome], range: SeedRange, promise: Option<&Promise>) -> Report {
    Report {
        range,
        flights: outcomes.len(),
        fault_free_flights: outcomes.iter().filter(|o| o.spec.fault.is_none()).count(),
        pair_flights: outcomes.iter().filter(|o| o.spec.second.is_some()).count(),
        fault_free_hours: outcomes.iter().map(|o| o.fault_free_s).sum::<f64>() / 3600.0,
        not_flown_through: outcomes
            .iter()
            .filter(|o| o.spec.fault.is_some() && !o.flown_through)
            .count(),
        misfits: outcomes.iter().filter(|o| o.misfit.is_some()).count(),
        detector: score(outcomes, |o| &o.detector, promise),
        gate: score(outcomes, |o| &o.gate, None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_poisson_bounds_match_the_chi_square_tables() {
        // Garwood: 0.5 chi2(tail; 2k) and 0.5 chi2(1 - tail; 2k + 2)
        for (k, upper) in [(0, 2.9957), (1, 4.7439), (5, 10.5130)] {
            assert!((poisson_upper(k, 0.05) - upper).abs() < 1e-3, "{k}");
        }
        for (k, lower, upper) in [(1, 0.0253, 5.5716), (4, 1.0899, 10.2416)] {
            assert!((poisson_lower(k, 0.025) - lower).abs() < 1e-3, "{k}");
            assert!((poisson_upper(k, 0.025) - upper).abs() < 1e-3, "{k}");
        }
        assert_eq!(poisson_lower(0, 0.025), 0.0);
        // mean 3: P(X <= 0) = 0.0498, P(X <= 6) = 0.9665, P(X <= 7) = 0.9881
        assert_eq!(poisson_quantile(3.0, 0.025), 0);
        assert_eq!(poisson_quantile(3.0, 0.975), 7);
    }

    #[test]
    fn a_count_is_as_predicted_only_within_the_predictions_poisson_range() {
        // 30 h at 0.1 per hour: 3 expected; at 0.05-0.2 per hour, 0 to 11 allowed
        let predicted = Some([0.05, 0.1, 0.2]);
        assert_eq!(
            FalseAlarms::new(0, 30.0, predicted).as_predicted,
            Some(true)
        );
        assert_eq!(
            FalseAlarms::new(11, 30.0, predicted).as_predicted,
            Some(true)
        );
        assert_eq!(
            FalseAlarms::new(12, 30.0, predicted).as_predicted,
            Some(false)
        );
        assert_eq!(FalseAlarms::new(3, 30.0, None).as_predicted, None);
    }
}
