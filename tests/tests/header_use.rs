//! Every macro, enum constant and initialiser of the shim's C header, used by a C and a C++
//! program that checks its values against the library's, and the alarm event a service publishes
//! delivered to C through `sitl_shim_poll_alarm`.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

use system_tests::{ARDUPILOT_CXX, C_FLAGS, FakeService, Reaped, Setup, build_client, output_ok};
use wire::Alarm;

/// What the header defines for its users: its macros (but its include guard and its own
/// assertion helpers), its enum constants, and its initialisers.
fn defined_names(header: &str) -> Vec<String> {
    let internal = [
        "SITL_SHIM_H",
        "SITL_SHIM_LAYOUT_CHECKED",
        "SITL_SHIM_STATIC_ASSERT",
    ];
    let mut names = Vec::new();
    for line in header.lines() {
        let trimmed = line.trim_start();
        let word = |rest: &str| {
            rest.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                .next()
                .unwrap_or("")
                .to_owned()
        };
        if let Some(rest) = trimmed.strip_prefix("#define ") {
            names.push(word(rest));
        } else if trimmed.starts_with("SITL_") && trimmed.contains(" = ") {
            names.push(word(trimmed));
        } else if let Some(rest) = trimmed.strip_prefix("static inline ") {
            let function = rest.split('(').next().unwrap_or("");
            names.push(word(function.rsplit(' ').next().unwrap_or("")));
        }
    }
    names.retain(|n| !n.is_empty() && !internal.contains(&n.as_str()));
    names
}

#[test]
fn a_c_and_a_cxx_program_use_every_definition_of_the_header_and_receive_an_alarm() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let header =
        std::fs::read_to_string(root.join("../client-sitl-shim/include/sitl_shim.h")).unwrap();
    let program = std::fs::read_to_string(root.join("c/header_use.c")).unwrap();
    let names = defined_names(&header);
    assert!(names.len() > 40, "{names:?}");
    for expected in [
        "SitlAlarm_COUNT",
        "SITL_ALARM_UNEXPLAINED",
        "sitl_shim_options_init",
    ] {
        assert!(
            names.iter().any(|n| n == expected),
            "{expected} in {names:?}"
        );
    }
    let unused: Vec<&String> = names
        .iter()
        .filter(|n| !program.contains(n.as_str()))
        .collect();
    assert!(unused.is_empty(), "header_use.c does not use {unused:?}");

    for (source, compiler, flags) in [
        ("header_use.c", "cc", &C_FLAGS[..]),
        ("header_use.cpp", "c++", &ARDUPILOT_CXX[..]),
    ] {
        let setup = Setup::new(&format!("hdr{}", compiler.len()));
        let client = build_client(source, compiler, flags);
        let mut child = Reaped(
            Command::new(&client)
                .arg(&setup.0)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap(),
        );
        let mut out = BufReader::new(child.0.stdout.take().unwrap());
        let mut line = String::new();
        out.read_line(&mut line).unwrap();
        assert_eq!(line, "ready\n", "{source}: {}", stderr_of(&mut child));
        let mut service = FakeService::new(&setup);
        service.event(Alarm::Baro, true);
        let status = child.0.wait().unwrap();
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut out, &mut rest).unwrap();
        assert!(
            status.success(),
            "{source}: {status}: {}",
            stderr_of(&mut child)
        );
        assert!(
            rest.starts_with("alarm baro raised at frame 0"),
            "{source}: {rest}"
        );
    }
    // the program also fails as it should: a wrong expectation is reported with its line
    let broken = program.replace(
        "CHECK(sizeof reasons / sizeof reasons[0] == SitlRejectReason_COUNT);",
        "CHECK(SitlRejectReason_COUNT == 8);",
    );
    assert_ne!(broken, program, "the check to break is there");
    let dir = tempfile::tempdir().unwrap();
    let source = dir.path().join("broken.c");
    std::fs::write(&source, broken).unwrap();
    let include = root.join("../client-sitl-shim/include");
    let binary = dir.path().join("broken");
    output_ok(
        Command::new("cc")
            .args(C_FLAGS)
            .arg(format!("-I{}", include.display()))
            .arg(&source)
            .arg("-o")
            .arg(&binary)
            .arg(system_tests::static_library())
            .args(["-lpthread", "-ldl", "-lrt", "-lm"]),
    );
    let out = Command::new(&binary).arg("unused").output().unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("SitlRejectReason_COUNT == 8"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn stderr_of(child: &mut Reaped) -> String {
    let mut text = String::new();
    if let Some(mut e) = child.0.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut text);
    }
    text
}
