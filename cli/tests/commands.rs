//! Every command the README documents is one the binary has, with its own `--help`; and the
//! binary lists no command the README leaves out (but `bench-peer`, which `bench` spawns). (This
//! is also what makes `cargo test --workspace` build the binary the system tests run.)

use std::process::Command;

fn binary() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sitl-observer"))
}

/// The commands of the README's `### \`sitl-observer NAME ...\`` headings.
fn documented() -> Vec<String> {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"))
        .expect("the README is beside the crates");
    readme
        .lines()
        .filter_map(|l| l.strip_prefix("### `sitl-observer "))
        .map(|rest| rest.split([' ', '`']).next().unwrap_or("").to_owned())
        .collect()
}

#[test]
fn the_readme_s_commands_are_the_binary_s() {
    let documented = documented();
    assert!(documented.len() >= 12, "{documented:?}");
    for command in &documented {
        let out = binary().args([command, "--help"]).output().unwrap();
        let help = String::from_utf8_lossy(&out.stdout);
        let error = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{command} --help: {help}{error}");
        assert!(
            help.contains(&format!("Usage: sitl-observer {command}")),
            "{command}: {help}"
        );
    }
    let out = binary().arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    let listed: Vec<&str> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter(|l| !l.starts_with("   "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    let undocumented: Vec<&&str> = listed
        .iter()
        .filter(|c| !documented.iter().any(|d| d == *c))
        .collect();
    assert!(
        undocumented.is_empty(),
        "not in the README: {undocumented:?}"
    );
}
