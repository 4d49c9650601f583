//! The `sitl-observer` binary run as a separate process: `place` answers checked independently
//! (nalgebra eigenvalues of A - B K), every rejection a non-zero exit with one line on stderr.

use std::path::Path;
use std::process::Output;

use nalgebra::{Complex, DMatrix};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde_json::{Value, json};
use system_tests::assert_refused;

fn sitl_observer(args: &[&str]) -> Output {
    system_tests::run(args)
}

fn place_file(dir: &Path, name: &str, problem: &Value) -> Output {
    let path = dir.join(name);
    std::fs::write(&path, problem.to_string()).unwrap();
    sitl_observer(&["place", "--input", path.to_str().unwrap()])
}

fn to_matrix(v: &Value) -> DMatrix<f64> {
    let rows = v.as_array().unwrap();
    let cols = rows[0].as_array().unwrap().len();
    DMatrix::from_fn(rows.len(), cols, |i, j| rows[i][j].as_f64().unwrap())
}

fn pole_of(v: &Value) -> Complex<f64> {
    match v {
        Value::Array(p) => Complex::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap()),
        n => Complex::new(n.as_f64().unwrap(), 0.0),
    }
}

/// Largest relative distance from a requested pole to its own eigenvalue of A - B K.
fn check_answer(problem: &Value, answer: &Value) -> f64 {
    let a = to_matrix(&problem["A"]);
    let b = to_matrix(&problem["B"]);
    let k = to_matrix(&answer["K"]);
    assert_eq!((k.nrows(), k.ncols()), (b.ncols(), a.nrows()));
    let eig = nalgebra::Schur::try_new(a - b * k, f64::EPSILON, 100_000)
        .expect("nalgebra's Schur iteration converges")
        .complex_eigenvalues();
    let mut taken = vec![false; eig.len()];
    let mut worst = 0.0f64;
    for p in problem["poles"].as_array().unwrap().iter().map(pole_of) {
        let (j, d) = (0..eig.len())
            .filter(|j| !taken[*j])
            .map(|j| (j, (eig[j] - p).norm()))
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap();
        taken[j] = true;
        worst = worst.max(d / p.norm());
    }
    worst
}

#[test]
fn place_answers_random_systems_with_k_poles_cond_and_iterations() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = StdRng::seed_from_u64(42);
    for (n, m, complex) in [
        (3, 1, false),
        (5, 2, true),
        (12, 3, true),
        (12, 4, false),
        (20, 5, true),
        (30, 6, true),
        (6, 6, true),
    ] {
        let a: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..n).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let b: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..m).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let mut poles = Vec::new();
        while poles.len() < n {
            let re = -1.0 - poles.len() as f64 * 0.37;
            if complex && n - poles.len() >= 2 && poles.len() % 3 == 0 {
                poles.push(json!([re, 0.8]));
                poles.push(json!([re, -0.8]));
            } else {
                poles.push(json!(re));
            }
        }
        let problem = json!({"A": a, "B": b, "poles": poles});
        let out = place_file(dir.path(), "p.json", &problem);
        assert!(
            out.status.success(),
            "n={n} m={m}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let answer: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(answer["computed_poles"].as_array().unwrap().len(), n);
        assert!(answer["cond"].as_f64().unwrap() >= 1.0);
        assert!(answer["iterations"].as_u64().is_some());
        let err = check_answer(&problem, &answer);
        let tolerance = if m >= 3 || m == n { 1e-9 } else { 1e-6 };
        assert!(err < tolerance, "n={n} m={m}: relative pole error {err:e}");
        // the reported achieved poles are the closed loop's
        for (want, got) in problem["poles"]
            .as_array()
            .unwrap()
            .iter()
            .zip(answer["computed_poles"].as_array().unwrap())
        {
            assert!((pole_of(want) - pole_of(got)).norm() <= 1e-6 * pole_of(want).norm());
        }
    }
}

#[test]
fn place_warns_when_a_pole_is_missed_by_more_than_10_percent() {
    // Wilkinson's polynomial: the companion-form closed loop of an integrator chain at -1 ... -20
    let n = 20;
    let a: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| f64::from(u8::from(j == i + 1))).collect())
        .collect();
    let b: Vec<Vec<f64>> = (0..n)
        .map(|i| vec![f64::from(u8::from(i == n - 1))])
        .collect();
    let poles: Vec<f64> = (1..=n).map(|i| -(i as f64)).collect();
    let dir = tempfile::tempdir().unwrap();
    let out = place_file(
        dir.path(),
        "w.json",
        &json!({"A": a, "B": b, "poles": poles}),
    );
    assert!(out.status.success());
    let answer: Value = serde_json::from_slice(&out.stdout).unwrap();
    let warnings = answer["warnings"].as_array().unwrap();
    assert!(!warnings.is_empty());
    assert!(warnings[0].as_str().unwrap().contains("more than 10 %"));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("missed a pole"),
        "the warning is logged too"
    );
}

#[test]
fn place_refuses_bad_input_with_one_line_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let a = json!([[0.0, 1.0], [2.0, -1.0]]);
    let b = json!([[0.0], [1.0]]);
    let cases = [
        (
            json!({"A": a, "B": b, "poles": [-1.0]}),
            "1 poles given for 2 states",
        ),
        (
            json!({"A": a, "B": b, "poles": [[-1.0, 1.0], -2.0]}),
            "no conjugate",
        ),
        (
            json!({"A": a, "B": b, "poles": [-1.0, -1.0]}),
            "rank(B) = 1",
        ),
        (
            json!({"A": [[1.0, 0.0], [0.0, 2.0]], "B": [[1.0], [0.0]], "poles": [-1.0, -2.0]}),
            "not controllable",
        ),
        (
            json!({"A": [[0.0, 1.0, 0.0], [2.0, -1.0]], "B": b, "poles": [-1.0, -2.0]}),
            "ragged",
        ),
        (
            json!({"A": a, "B": [[1.0]], "poles": [-1.0, -2.0]}),
            "B has 1 rows",
        ),
        (json!({"A": a, "poles": [-1.0, -2.0]}), "missing field `B`"),
        (
            json!({"A": a, "B": b, "poles": [-1.0, -2.0], "Q": 1}),
            "unknown field `Q`",
        ),
    ];
    for (i, (problem, needle)) in cases.iter().enumerate() {
        assert_refused(
            &place_file(dir.path(), &format!("bad{i}.json"), problem),
            needle,
        );
    }
    // not JSON numbers at all: NaN, and a literal out of f64's range
    let path = dir.path().join("raw.json");
    for raw in [
        r#"{"A": [[0, 1], [2, NaN]], "B": [[0], [1]], "poles": [-1, -2]}"#,
        r#"{"A": [[0, 1], [2, 1e999]], "B": [[0], [1]], "poles": [-1, -2]}"#,
    ] {
        std::fs::write(&path, raw).unwrap();
        let out = sitl_observer(&["place", "--input", path.to_str().unwrap()]);
        assert_refused(&out, "not a valid placement problem");
    }
    assert_refused(
        &sitl_observer(&["place", "--input", "/nonexistent/p.json"]),
        "cannot read",
    );
}

#[test]
fn gain_prints_h_and_honours_a_config_or_names_its_error() {
    // the default: the 16 sensor channels, 12 independent
    let out = sitl_observer(&["gain", "--json"]);
    assert!(out.status.success());
    let g: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (to_matrix(&g["H"]).nrows(), to_matrix(&g["H"]).ncols()),
        (12, 16)
    );
    assert_eq!(g["rank"], 12);
    assert_eq!(g["measured"][6], "baro_alt");
    let out = sitl_observer(&["gain"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("12 independent directions"));

    // the report's: every true state, H = A - diag(poles)
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.toml");
    std::fs::write(&path, "[observer]\nmeasured = \"truth\"\n").unwrap();
    let out = sitl_observer(&["gain", "--json", "--config", path.to_str().unwrap()]);
    let g: Value = serde_json::from_slice(&out.stdout).unwrap();
    let h = to_matrix(&g["H"]);
    assert_eq!((h.nrows(), h.ncols()), (12, 12));
    assert!((h[(0, 0)] - 23.0).abs() < 1e-12);
    assert!((h[(11, 11)] - 12.0).abs() < 1e-12);
    assert!((h[(3, 10)] + 9.807).abs() < 1e-12);

    std::fs::write(&path, "[observer]\nmeasured = [\"n\", \"e\", \"d\", \"p\", \"q\", \"r\", \"roll\", \"pitch\", \"yaw\"]\npsi0 = 1.0\n").unwrap();
    let out = sitl_observer(&["gain", "--json", "--config", path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let g: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(to_matrix(&g["H"]).ncols(), 9);
    assert!(g["max_relative_error"].as_f64().unwrap() < 1e-9);

    let out = sitl_observer(&["gain", "--config", path.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("Eigenvalues of A - H C"));

    std::fs::write(&path, "[vehicle]\nmass = \"heavy\"\n").unwrap();
    assert_refused(
        &sitl_observer(&["gain", "--config", path.to_str().unwrap()]),
        "mass",
    );
    // in the observer's language: what the channels cannot see, and what would see it
    std::fs::write(&path, "[observer]\nmeasured = [\"n\", \"e\"]\n").unwrap();
    assert_refused(
        &sitl_observer(&["gain", "--config", path.to_str().unwrap()]),
        "no channel sees d, vd, r, yaw",
    );
    std::fs::write(&path, "[observer]\npoles = [-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1]\nmeasured = [\"gps_n\", \"gps_e\", \"gps_d\", \"ahrs_yaw\"]\n").unwrap();
    assert_refused(
        &sitl_observer(&["gain", "--config", path.to_str().unwrap()]),
        "cannot be placed",
    );
    std::fs::write(
        &path,
        "[observer]\npoles = [-23, -22, -21, -20, -19, -18, -17, -16, -15, -14, -13, 0.5]\n",
    )
    .unwrap();
    assert_refused(
        &sitl_observer(&["gain", "--config", path.to_str().unwrap()]),
        "observer.poles[11] = 0.5 is not in the left half-plane",
    );
}

#[test]
fn serve_replay_and_watch_refuse_bad_settings_and_files_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("c.toml");
    let path = config.to_str().unwrap();
    let prefix = format!("cli{}_", std::process::id());
    let serve = |extra: &[&str]| {
        let mut args = vec!["serve", "--iceoryx-prefix", &prefix, "--config", path];
        args.extend_from_slice(extra);
        sitl_observer(&args)
    };
    for (text, needle) in [
        ("[service]\nwiat = \"spin\"\n", "wiat"),
        ("[frames]\nmax_period_us = 0\n", "frames.max_period_us"),
        (
            "[observer]\nrelinearise_yaw_deg = -1\n",
            "relinearise_yaw_deg",
        ),
        ("[service]\nwait = \"often\"\n", "often"),
        (
            "[service]\ncpus = [1023]\n",
            "service.cpus: CPU 1023 is not available",
        ),
    ] {
        std::fs::write(&config, text).unwrap();
        assert_refused(&serve(&[]), needle);
    }
    // a design error says its cause once
    std::fs::write(&config, "[observer]\npoles = [-1.0, -2.0]\n").unwrap();
    let out = serve(&[]);
    assert_refused(&out, "2 poles given for 12 states");
    let said = String::from_utf8_lossy(&out.stderr);
    assert_eq!(said.matches("2 poles given").count(), 1, "{said}");
    std::fs::write(&config, "").unwrap();
    assert_refused(&serve(&["--relinearise-yaw", "200"]), "relinearise_yaw_deg");
    assert_refused(&serve(&["--summary-every=-1"]), "summary_interval_s");
    assert_refused(&serve(&["--cpus", "1023"]), "service.cpus: CPU 1023");
    let missing = dir.path().join("none.toml");
    assert_refused(
        &sitl_observer(&["serve", "--config", missing.to_str().unwrap()]),
        "cannot read configuration",
    );

    let frames = dir.path().join("frames.csv");
    let out = dir.path().join("out.csv");
    // the rows below hold the true state alone, which the observer measures with this
    let truth = dir.path().join("truth.toml");
    std::fs::write(&truth, "[observer]\nmeasured = \"truth\"\n").unwrap();
    let replay = || {
        sitl_observer(&[
            "replay",
            "--frames",
            frames.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--config",
            truth.to_str().unwrap(),
        ])
    };
    assert_refused(&replay(), "cannot open");
    let header = "time_us,frame_count,n,e,d,vn,ve,vd,p,q,r,roll,pitch,yaw,pwm1,pwm2,pwm3,pwm4";
    std::fs::write(&frames, format!("{header}\n10,1,0,0,0,0,0,0,0,0,0,0,0,0,1500,1500,1500,1500\n11,2,0,0,0,0,zero,0,0,0,0,0,0,0,1500,1500,1500,1500\n")).unwrap();
    let out = replay();
    assert_refused(&out, "line 3: ve `zero`");
    let said = String::from_utf8_lossy(&out.stderr);
    assert_eq!(said.matches("is not a number").count(), 1, "{said}");
    std::fs::write(&frames, header.replace("pitch", "tilt")).unwrap();
    assert_refused(&replay(), "tilt");

    assert_refused(&sitl_observer(&["watch", "--every", "0"]), "--every");
    wire::services::remove_setup_files(&prefix);
}

#[test]
fn help_names_files_that_exist() {
    let help = system_tests::run_ok(&["serve", "--help"]);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for word in help.split(|c: char| c.is_whitespace() || c == '`') {
        if word.ends_with(".toml") && !word.contains("FILE") {
            assert!(
                root.join(word).exists(),
                "serve --help names {word}, which does not exist"
            );
        }
    }
    assert!(help.contains("sitl-observer.example.toml"), "{help}");
}
