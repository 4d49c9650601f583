//! `sitl-observer bench` end to end: every transport measured, the JSON line in its documented
//! shape, extra subscribers spawned, and a bad rate refused.

use serde_json::Value;

#[test]
fn bench_measures_every_transport_and_prints_one_json_line() {
    let stdout = system_tests::run_ok(&[
        "bench",
        "--frames",
        "300",
        "--rate",
        "max",
        "--subscribers",
        "2",
        "--json",
    ]);
    assert_eq!(stdout.trim_end().lines().count(), 1, "one line: {stdout}");
    let v: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["rate_hz"], "max");
    assert_eq!(v["frames"], 300);
    assert_eq!(v["subscribers"], 2);
    assert_eq!(v["wait"], "hybrid");
    // `auto`: the SITL side on the first CPU, the service side on the last
    let cpus = service::sched::allowed().unwrap();
    match cpus[..] {
        [first, .., last] => assert_eq!(
            v["cpus"],
            serde_json::json!({"sitl": first, "service": last})
        ),
        _ => assert!(v["cpus"].is_null(), "one CPU: nothing to pin apart"),
    }
    assert_eq!(v["rounds"], 6, "the default");
    for name in ["shm", "udp", "udp_spin", "iceoryx2_raw", "floor"] {
        let t = &v["transports"][name];
        // six rounds of 50 frames each; the median of each quantile within its spread
        let rounds = t["rounds"]
            .as_array()
            .unwrap_or_else(|| panic!("{name}: {t}"));
        assert_eq!(rounds.len(), 6, "{name}");
        for q in ["p50_us", "p99_us", "p999_us"] {
            let spread = &t[format!("{q}_spread")];
            let (lo, hi, m) = (
                spread[0].as_f64().unwrap(),
                spread[1].as_f64().unwrap(),
                t[q].as_f64().unwrap(),
            );
            assert!(lo <= m && m <= hi, "{name}.{q}: {m} outside {spread}");
            let per_round: Vec<f64> = rounds.iter().map(|r| r[q].as_f64().unwrap()).collect();
            assert!(
                per_round.contains(&lo) && per_round.contains(&hi),
                "{name}.{q}"
            );
        }
        let q: Vec<f64> = ["p50_us", "p99_us", "p999_us", "max_us"]
            .iter()
            .map(|k| t[k].as_f64().unwrap_or_else(|| panic!("{name}.{k} in {t}")))
            .collect();
        assert!(
            q[0] > 0.0 && q.windows(2).all(|w| w[0] <= w[1]),
            "{name}: {q:?}"
        );
        // at `max` every frame waits for its answer: none is late, few if any lost
        assert_eq!(t["deadline_misses"], 0, "{name}");
        assert!(t["lost"].as_u64().unwrap() < 30, "{name}: {t}");
    }
    let service = &v["service"];
    assert!(
        (0.0..=2.0).contains(&service["cpu_share"].as_f64().unwrap()),
        "{service}"
    );
    let rss = service["rss_mb"].as_f64().unwrap();
    assert!(
        rss > 1.0 && rss <= service["peak_rss_mb"].as_f64().unwrap(),
        "{service}"
    );
}

#[test]
fn a_soak_sums_up_every_window_with_the_services_rss() {
    let stdout = system_tests::run_ok(&[
        "bench",
        "--duration",
        "3s",
        "--window",
        "1",
        "--subscribers",
        "2",
        "--json",
    ]);
    let v: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(
        (v["duration_s"].as_f64(), v["frames"].as_u64()),
        (Some(3.0), Some(3600))
    );
    let transports = v["transports"].as_object().unwrap();
    assert_eq!(transports.keys().collect::<Vec<_>>(), ["shm"], "{v}");
    let windows = v["windows"].as_array().unwrap();
    assert_eq!(windows.len(), 3, "{v}");
    for (k, w) in windows.iter().enumerate() {
        assert_eq!(w["start_s"].as_f64(), Some(k as f64), "{w}");
        let p50 = w["p50_us"].as_f64().unwrap();
        assert!(p50 > 0.0 && p50 <= w["max_us"].as_f64().unwrap(), "{w}");
    }
    // the windows' lost frames add up to the run's
    let lost: u64 = windows.iter().map(|w| w["lost"].as_u64().unwrap()).sum();
    assert_eq!(lost, v["transports"]["shm"]["lost"].as_u64().unwrap());
    let service = &v["service"];
    assert!(service["rss_start_mb"].as_f64().unwrap() > 1.0, "{service}");
    assert!(windows[0]["rss_mb"].as_f64().unwrap() > 1.0, "{v}");
}

#[test]
fn a_bad_rate_or_placement_is_refused_with_one_line() {
    system_tests::assert_refused(&system_tests::run(&["bench", "--rate", "fast"]), "--rate");
    system_tests::assert_refused(
        &system_tests::run(&["bench", "--rounds", "0"]),
        "--rounds 0 must be between 1 and --frames",
    );
    system_tests::assert_refused(
        &system_tests::run(&["bench", "--cpus", "0,1023"]),
        "--cpus 0,1023: CPU 1023 is not available",
    );
    system_tests::assert_refused(&system_tests::run(&["bench", "--cpus", "0"]), "two CPUs");
    system_tests::assert_refused(
        &system_tests::run(&["bench", "--cpus", "first"]),
        "--cpus first",
    );
    system_tests::assert_refused(
        &system_tests::run(&["bench", "--duration", "soon"]),
        "--duration soon",
    );
    system_tests::assert_refused(
        &system_tests::run(&["bench", "--duration", "1s", "--rate", "max"]),
        "not `max`",
    );
}
