//! Who may talk to the service: another local user can neither read frames or residuals nor
//! inject frames, nor stop the setup by overwriting its management file; the observed flight goes
//! on untouched. The other user is uid/gid 65534 (`nobody`), which the suite switches to, so it
//! runs as root, as CI does.

use std::os::unix::process::CommandExt;
use std::process::{Command, Output};

use simulator::model_flight::turning_hover;
use system_tests::{C_FLAGS, Service, Setup, Sitl, binary, build_client, count};

const NOBODY: u32 = 65534;

/// `program args` run as the other user.
fn as_nobody(program: &std::path::Path, args: &[&str]) -> Output {
    // as root, std also drops the supplementary groups when it sets the uid
    Command::new(program)
        .args(args)
        .uid(NOBODY)
        .gid(NOBODY)
        .output()
        .expect("the other user's process runs")
}

/// Whether the other user may open `path` for reading (or, with `write`, for writing).
fn nobody_may_open(path: &std::path::Path, write: bool) -> bool {
    let flag = if write { "-w" } else { "-r" };
    let test = format!("test {flag} '{}'", path.display());
    let out = as_nobody(std::path::Path::new("/bin/sh"), &["-c", &test]);
    out.status.success()
}

#[test]
fn another_user_can_neither_read_nor_inject_frames_nor_stop_the_setup() {
    assert_eq!(
        // SAFETY: geteuid takes nothing and cannot fail
        unsafe { libc::geteuid() },
        0,
        "this test runs another user's processes: run the suite as root (CI does)"
    );
    let setup = Setup::new("access");
    let service = Service::start(&setup, &[]);
    let mut sitl = Sitl::open(&setup.0);
    let flight = turning_hover(1.0, 833, 0.0, 0.01);
    let (first, second) = flight.split_at(600);
    sitl.fly(first);

    // the frames and residuals in shared memory and iceoryx2's directory are closed to others
    let files = setup.files();
    assert!(files.len() > 5, "{files:?}");
    for file in &files {
        assert!(
            !nobody_may_open(file, false),
            "another user can read {}",
            file.display()
        );
        assert!(
            !nobody_may_open(file, true),
            "another user can write {}",
            file.display()
        );
    }
    // the commands refuse at once, saying why
    let watch = as_nobody(
        &binary(),
        &["watch", "--iceoryx-prefix", &setup.0, "--lines", "1"],
    );
    assert!(!watch.status.success());
    let said = String::from_utf8_lossy(&watch.stderr);
    assert!(said.contains("iceoryx2"), "{said}");
    let client = build_client("roundtrip.c", "cc", &C_FLAGS);
    let inject = as_nobody(&client, &[&setup.0, "100"]);
    assert!(!inject.status.success());
    assert!(
        String::from_utf8_lossy(&inject.stderr).contains("open failed"),
        "{}",
        String::from_utf8_lossy(&inject.stderr)
    );

    // the flight went on, with nothing of the other user's in it; and a new link still opens
    let answers = sitl.fly(second);
    assert_eq!(answers.len(), second.len());
    drop(sitl);
    Sitl::open(&setup.0).fly(&turning_hover(0.01, 833, 0.0, 0.0));
    let report = service.stop();
    assert_eq!(count(&report, "rejected"), 0, "{report}");
    assert_eq!(count(&report, "lost"), 0, "{report}");
}
