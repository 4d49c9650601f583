//! Bad input at scale, over every input a user or a peer controls: frames of arbitrary bytes
//! through the pipeline, mutated `frames.csv` files for `replay`, mutated configuration and
//! scenario files, and arguments of every kind through the shim's C ABI. (SIM_JSON datagrams are
//! fuzzed against the backend in `sim_json.rs`.) Never a panic or a hang; a refusal is one line
//! that names the offending line, key or field.
//!
//! Each test is seeded: CI runs a fixed seed and a few thousand cases; a long local run is
//! `SITL_FUZZ_CASES=1000000 cargo test --workspace --release --test bad_input`, and
//! `SITL_FUZZ_SEED=N` explores another sequence (the failing seed is in every message).

use std::ffi::{CStr, CString, OsStr};

use rand::rngs::StdRng;
use rand::{Rng, RngExt, SeedableRng};
use recording::frames_csv::{FramesCsv, FramesReader};
use service::pipeline::Pipeline;
use service::settings::Settings;
use simulator::model_flight::turning_hover;
use simulator::scenario::Scenario;
use sitl_shim::*;
use system_tests::{Setup, assert_refused, fuzz_cases, fuzz_seed, run};
use wire::{Frame, Residual, Status};

/// A random edit of `text`: a character deleted, inserted or replaced, a line dropped or
/// doubled, or the text cut short.
fn mutate(rng: &mut StdRng, text: &str) -> String {
    const ODD: [&str; 14] = [
        ",", ".", "-", "e", "9", " ", "\"", "=", "[", "]", "nan", "inf", "\u{fc}", "\0",
    ];
    let mut chars: Vec<char> = text.chars().collect();
    if chars.is_empty() {
        return ODD[rng.random_range(0..ODD.len())].to_owned();
    }
    let at = rng.random_range(0..chars.len());
    match rng.random_range(0..6) {
        0 => {
            chars.remove(at);
        }
        1 => {
            let odd: Vec<char> = ODD[rng.random_range(0..ODD.len())].chars().collect();
            chars.splice(at..at, odd);
        }
        2 => chars[at] = char::from(rng.random_range(0x20u8..0x7f)),
        3 | 4 => {
            let mut lines: Vec<&str> = text.lines().collect();
            let k = rng.random_range(0..lines.len());
            if rng.random() {
                lines.remove(k);
            } else {
                lines.insert(k, lines[k]);
            }
            return lines.join("\n") + "\n";
        }
        _ => chars.truncate(at),
    }
    chars.into_iter().collect()
}

#[test]
fn frames_of_arbitrary_bytes_never_panic_and_always_say_what_they_are() {
    let seed = fuzz_seed(7);
    let mut rng = StdRng::seed_from_u64(seed);
    let mut p = Pipeline::new(&Settings::default()).unwrap();
    let good = turning_hover(0.2, 833, 0.2, 0.02);
    let mut seen = [0u64; 4];
    for k in 0..fuzz_cases(20_000) {
        let mut frame = good[k % good.len()];
        match rng.random_range(0..5) {
            0 => {
                // every byte random
                let mut bytes = [0u8; std::mem::size_of::<Frame>()];
                rng.fill_bytes(&mut bytes);
                // SAFETY: Frame is repr(C) of integers and f64s without padding (its layout test pins it): every byte pattern is a Frame
                frame = unsafe {
                    std::mem::transmute::<[u8; std::mem::size_of::<Frame>()], Frame>(bytes)
                };
            }
            1 => frame.frame_count = rng.random(),
            2 => frame.time_us = rng.random(),
            3 => frame.pwm_count = rng.random(),
            _ => frame.pwm[rng.random_range(0..4)] = rng.random(),
        }
        let out = p.process(&frame);
        p.relinearise_if_due();
        let status = out.residual.status().expect("a known status");
        seen[status as usize] += 1;
        out.residual.reason().expect("a known reason");
        if status == Status::Rejected {
            assert!(
                out.residual.r.iter().all(|r| r.is_nan()),
                "seed {seed} case {k}"
            );
        } else {
            assert!(
                out.residual.xhat.iter().all(|x| x.is_finite()),
                "seed {seed} case {k}: a taken frame gives a finite estimate"
            );
        }
    }
    assert!(
        seen[Status::Rejected as usize] > 0 && seen[Status::Reinitialised as usize] > 0,
        "{seen:?}"
    );
}

/// A valid `frames.csv` of a short flight.
fn frames_csv() -> String {
    let mut csv = FramesCsv::new(Vec::new()).unwrap();
    for f in turning_hover(0.05, 833, 0.1, 0.02) {
        csv.write(&f).unwrap();
    }
    String::from_utf8(csv.finish().unwrap()).unwrap()
}

#[test]
fn mutated_frames_files_are_read_or_refused_naming_the_line() {
    let seed = fuzz_seed(11);
    let mut rng = StdRng::seed_from_u64(seed);
    let original = frames_csv();
    let rows = original.lines().count();
    let (mut refused, mut read) = (0, 0);
    for case in 0..fuzz_cases(5_000) {
        let mut text = original.clone();
        for _ in 0..rng.random_range(1..4) {
            text = mutate(&mut rng, &text);
        }
        let context = format!("seed {seed} case {case}");
        match FramesReader::new(text.as_bytes()) {
            Err(e) => {
                let message = e.to_string();
                assert!(
                    message.starts_with("header") || message.starts_with("cannot read"),
                    "{context}: {message}"
                );
                refused += 1;
            }
            Ok(reader) => {
                for row in reader {
                    match row {
                        Ok(frame) => {
                            assert!(frame.pwm_count as usize <= wire::frame::MAX_CHANNELS);
                            read += 1;
                        }
                        Err(e) => {
                            let message = e.to_string();
                            let line: usize = message
                                .strip_prefix("line ")
                                .and_then(|m| m.split(':').next())
                                .and_then(|n| n.parse().ok())
                                .unwrap_or_else(|| panic!("{context}: no line in {message:?}"));
                            assert!(line >= 2 && line <= rows + 2, "{context}: {message}");
                            assert!(!message.contains('\n'), "{context}: {message}");
                            refused += 1;
                        }
                    }
                }
            }
        }
    }
    assert!(refused > 0 && read > 0, "{refused} refused, {read} read");

    // and the binary says so in one line, never with a panic
    let dir = tempfile::tempdir().unwrap();
    for case in 0..fuzz_cases(20).min(200) {
        let once = mutate(&mut rng, &original);
        let text = mutate(&mut rng, &once);
        let path = dir.path().join("frames.csv");
        std::fs::write(&path, &text).unwrap();
        let out = dir.path().join("out.csv");
        let result = run(&[
            "replay",
            "--frames",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        if !result.status.success() {
            assert_eq!(
                result.status.code(),
                Some(1),
                "seed {seed} case {case}: not a panic"
            );
            assert_refused(&result, "frames.csv");
        }
    }
}

/// Random TOML values of every type, to put where a key's value was.
const VALUES: [&str; 12] = [
    "\"text\"",
    "-1",
    "0",
    "1e400",
    "nan",
    "-inf",
    "true",
    "[]",
    "[1, \"a\"]",
    "{}",
    "1979-05-27",
    "18446744073709551616",
];

/// The settings or scenario text with one key's value replaced, and that key.
fn replace_a_value(rng: &mut StdRng, text: &str) -> Option<(String, String)> {
    let lines: Vec<&str> = text.lines().collect();
    let keyed: Vec<usize> = (0..lines.len())
        .filter(|&i| {
            let l = lines[i].trim_start();
            !l.starts_with('#') && !l.starts_with('[') && l.contains(" = ")
        })
        .collect();
    if keyed.is_empty() {
        return None;
    }
    let i = keyed[rng.random_range(0..keyed.len())];
    let key = lines[i].trim_start().split(" = ").next()?.to_owned();
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    out[i] = format!("{key} = {}", VALUES[rng.random_range(0..VALUES.len())]);
    Some((out.join("\n") + "\n", key))
}

/// Checks that a refusal is one line, and names `key` when a value was replaced.
fn assert_one_line_naming(message: &str, key: Option<&str>, context: &str) {
    assert!(
        !message.is_empty() && !message.contains('\n'),
        "{context}: {message:?}"
    );
    if let Some(key) = key {
        assert!(
            message.contains(key),
            "{context}: {message:?} does not name {key}"
        );
    }
}

#[test]
fn mutated_configurations_are_taken_or_refused_in_one_line_naming_the_key() {
    let seed = fuzz_seed(13);
    let mut rng = StdRng::seed_from_u64(seed);
    let example = include_str!("../../sitl-observer.example.toml");
    let (mut refused, mut taken) = (0, 0);
    for case in 0..fuzz_cases(3_000) {
        let context = format!("seed {seed} case {case}");
        let (text, key) = match rng.random_range(0..2) {
            0 => match replace_a_value(&mut rng, example) {
                Some((text, key)) => (text, Some(key)),
                None => continue,
            },
            _ => (mutate(&mut rng, example), None),
        };
        match Settings::from_toml_str(&text) {
            Ok(settings) => {
                // what is taken designs an observer or says why not, without a panic
                let _ = Pipeline::new(&settings);
                taken += 1;
            }
            Err(e) => {
                assert_one_line_naming(&e.to_string(), key.as_deref(), &context);
                refused += 1;
            }
        }
    }
    assert!(refused > 0 && taken > 0, "{refused} refused, {taken} taken");
}

#[test]
fn mutated_scenarios_are_taken_or_refused_in_one_line_naming_the_key() {
    let seed = fuzz_seed(17);
    let mut rng = StdRng::seed_from_u64(seed);
    let scenario = "[[fault]]\nkind = \"gps-glitch\"\nvalue = [15.0, 10.0, 0.0]\nstart_s = 60.0\nramp_s = 2.0\nend_s = 90.0\n\n[[fault]]\nkind = \"baro-drift\"\nvalue = [0.5, 0.0, 0.0]\nstart_s = 10.0\n";
    Scenario::from_toml_str(scenario).expect("the base scenario is valid");
    let (mut refused, mut taken) = (0, 0);
    for case in 0..fuzz_cases(3_000) {
        let context = format!("seed {seed} case {case}");
        let (text, key) = match rng.random_range(0..2) {
            0 => {
                let (text, key) = replace_a_value(&mut rng, scenario).unwrap();
                (text, Some(key))
            }
            _ => (mutate(&mut rng, scenario), None),
        };
        match Scenario::from_toml_str(&text) {
            Ok(_) => taken += 1,
            Err(e) => {
                assert_one_line_naming(&e.to_string(), key.as_deref(), &context);
                refused += 1;
            }
        }
    }
    assert!(refused > 0 && taken > 0, "{refused} refused, {taken} taken");
}

/// The codes the C ABI documents.
const CODES: [i32; 9] = [
    SITL_SHIM_OK,
    SITL_SHIM_NO_DATA,
    SITL_SHIM_TIMEOUT,
    SITL_SHIM_STALE,
    SITL_SHIM_ERR_NULL,
    SITL_SHIM_ERR_INVALID,
    SITL_SHIM_ERR_TRANSPORT,
    SITL_SHIM_ERR_INCOMPATIBLE,
    SITL_SHIM_ERR_INTERNAL,
];

/// Checks a C ABI return: a documented code, never a caught panic, a reason with every error.
fn assert_code(code: i32, call: &str, context: &str) {
    assert!(CODES.contains(&code), "{context}: {call} returned {code}");
    assert_ne!(
        code, SITL_SHIM_ERR_INTERNAL,
        "{context}: {call} panicked inside"
    );
    if code < 0 {
        // SAFETY: sitl_shim_last_error never returns null, and its text stays valid until the next failing call on this thread
        let reason = unsafe { CStr::from_ptr(sitl_shim_last_error()) };
        assert!(
            !reason.is_empty(),
            "{context}: {call} failed without a reason"
        );
    }
}

#[test]
fn the_c_abi_answers_arguments_of_every_kind_with_a_documented_code() {
    let seed = fuzz_seed(19);
    let mut rng = StdRng::seed_from_u64(seed);
    let setup = Setup::new("abi");
    // (never the default setup: a user's own SITL and service may be running in it)
    let prefixes: Vec<Option<CString>> = vec![
        Some(CString::new(setup.0.clone()).unwrap()),
        Some(CString::new("").unwrap()),
        Some(CString::new("a/b").unwrap()),
        Some(CString::new("x".repeat(300)).unwrap()),
        Some(CString::new(vec![0xff, 0xfe, b'a']).unwrap()),
    ];
    let flight = turning_hover(0.05, 833, 0.0, 0.01);
    for case in 0..fuzz_cases(300) {
        let context = format!("seed {seed} case {case}");
        // a buffer of options: any size, any bytes after the known fields, a prefix from the list
        let prefix = &prefixes[rng.random_range(0..prefixes.len())];
        // the setup's own prefix most of the time, so that most shims open and are exercised
        let prefix = if rng.random_range(0..3) == 0 {
            prefix
        } else {
            &prefixes[1]
        };
        let mut bytes = [0u8; 64];
        let options = SitlShimOptions {
            size: [0, 4, 24, 32, 40, 48, 64][rng.random_range(0..7)],
            instance: [0, 1, u32::MAX][rng.random_range(0..3)],
            wait_for_residuals: rng.random_range(0..3),
            reserved: 0,
            timeout_us: rng.random_range(0..2_000),
            prefix: prefix.as_ref().map_or(std::ptr::null(), |p| p.as_ptr()),
            spin_us: rng.random_range(0..50),
        };
        // SAFETY: from a live local of its size into a buffer at least that long, which does not overlap it
        unsafe {
            std::ptr::copy_nonoverlapping(
                (&options as *const SitlShimOptions).cast::<u8>(),
                bytes.as_mut_ptr(),
                std::mem::size_of::<SitlShimOptions>(),
            )
        };
        if rng.random() {
            bytes[std::mem::size_of::<SitlShimOptions>()..].fill(rng.random());
        }
        let mut shim = std::ptr::null_mut();
        // SAFETY: null pointers, which every call of the C API refuses without reading
        let code = unsafe { sitl_shim_open(bytes.as_ptr().cast(), &mut shim) };
        assert_code(code, "sitl_shim_open", &context);
        assert_eq!(code == SITL_SHIM_OK, !shim.is_null(), "{context}");
        if shim.is_null() {
            continue;
        }
        for _ in 0..rng.random_range(1..20) {
            let mut frame = flight[rng.random_range(0..flight.len())];
            if rng.random() {
                frame.pwm_count = rng.random_range(0..64);
                frame.frame_count = rng.random();
            }
            let mut out = Residual::pending(0, 0, 0);
            let code = match rng.random_range(0..4) {
                // SAFETY: a shim this test opened and has not closed, and pointers to live locals
                0 => unsafe { sitl_shim_publish(shim, &frame) },
                // SAFETY: a shim this test opened and has not closed, and pointers to live locals
                1 => unsafe { sitl_shim_poll_residual(shim, &mut out) },
                // SAFETY: a shim this test opened and has not closed, and pointers to live locals
                2 => unsafe {
                    sitl_shim_wait_residual(
                        shim,
                        frame.frame_count,
                        rng.random_range(1..200),
                        &mut out,
                    )
                },
                _ => {
                    let mut stats = SitlShimStats {
                        size: [0, 8, 40, 48, 56][rng.random_range(0..5)],
                        ..SitlShimStats::default()
                    };
                    // SAFETY: a shim this test opened and has not closed, and pointers to live locals
                    unsafe { sitl_shim_stats(shim, &mut stats) }
                }
            };
            assert_code(code, "a call on an open shim", &context);
        }
        // SAFETY: a shim this test opened, not used after this
        unsafe { sitl_shim_close(shim) };
    }
}

#[test]
fn a_bad_recording_or_dashboard_flag_is_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nothing");
    assert_refused(
        &run(&[OsStr::new("plot"), missing.as_os_str()]),
        "residuals.csv",
    );
    let header = "time_us,frame_count,status,alarms,y_gps_n,r_gps_n";
    for (body, needle) in [
        (
            "1000,1,ok,-,0.5,0.1\n2000,2,ok,-,0.5,x\n",
            "residuals.csv:3: `x` is not a number",
        ),
        ("1000,1,ok,-,0.5\n", "residuals.csv:2: 5 fields"),
        (
            "1000,1,rejected/non-finite,-,NaN,NaN\n",
            "no frame the observer took",
        ),
    ] {
        std::fs::write(
            dir.path().join("residuals.csv"),
            format!("{header}\n{body}"),
        )
        .unwrap();
        assert_refused(&run(&[OsStr::new("plot"), dir.path().as_os_str()]), needle);
    }
    std::fs::write(dir.path().join("residuals.csv"), "time_us,status\n").unwrap();
    assert_refused(
        &run(&[OsStr::new("plot"), dir.path().as_os_str()]),
        "no `alarms` column",
    );
    let exists = dir.path().join("residuals.csv");
    for (args, needle) in [
        (
            vec!["dashboard", "--rate", "0"],
            "--rate 0 must be a positive number",
        ),
        (
            vec!["dashboard", "--mcap", exists.to_str().unwrap()],
            "exists",
        ),
        (
            vec!["dashboard", "--plotjuggler-rate=-1"],
            "--plotjuggler-rate",
        ),
    ] {
        assert_refused(&run(&args), needle);
    }
}
