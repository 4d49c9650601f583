//! A setup's files go with its last process: `serve`, `dashboard`, `watch` and the shim, each
//! stopped as a user stops it (SIGINT, SIGTERM, closing the shim), leave nothing in /dev/shm or
//! /tmp/iceoryx2 once the last of them is gone, and none removes a file another still uses.

use simulator::model_flight::turning_hover;
use system_tests::{Service, Setup, Sitl};

#[test]
fn the_last_process_of_a_setup_leaves_no_file_and_none_removes_one_in_use() {
    let setup = Setup::new("depart");
    let service = Service::start(&setup, &[]);
    let dashboard = Service::dashboard(&setup, &[]);
    let mut sitl = Sitl::open(&setup.0);
    let flight = turning_hover(0.5, 833, 0.0, 0.01);
    assert_eq!(sitl.fly(&flight).len(), flight.len());
    let named = |ending: &str| {
        setup
            .files()
            .iter()
            .any(|f| f.to_string_lossy().ends_with(ending))
    };
    assert!(named(".rendezvous1") && named(".global_mgmt") && named("_observer.claim"));

    // the service leaves first, on SIGINT: the shim and the dashboard are still in the setup, so
    // the files they share stay, and a new service answers the shim through them at once
    service.stop_by(libc::SIGINT);
    assert!(
        named(".rendezvous1") && named(".global_mgmt"),
        "{:#?}",
        setup.files()
    );
    let service = Service::start(&setup, &[]);
    let mut again = flight.clone();
    for (k, f) in again.iter_mut().enumerate() {
        f.frame_count = flight.len() as u32 + 1 + k as u32;
        f.time_us += flight.last().unwrap().time_us;
    }
    assert_eq!(sitl.fly(&again).len(), again.len());
    assert_eq!(sitl.stats().timeouts, 0, "every answer came in time");

    // then everyone, each as a user would stop it
    service.stop_by(libc::SIGTERM);
    drop(sitl);
    assert!(
        !setup.files().is_empty(),
        "the dashboard is still in the setup"
    );
    dashboard.stop_by(libc::SIGINT);
    assert!(
        setup.files().is_empty(),
        "left behind: {:#?}",
        setup.files()
    );
}

#[test]
fn a_setup_whose_prefix_extends_anothers_keeps_its_files_when_the_other_leaves() {
    let short = Setup::new("pre");
    let longer = Setup(format!("{}ab_", short.0));
    let kept = Service::start(&longer, &[]);
    let service = Service::start(&short, &[]);
    service.stop();
    // the short prefix's files are gone; those of the longer one, which start with it, stay
    // (the nodes' directories, named by node id, are the longer one's nodes)
    let files = short.files();
    assert!(
        files.iter().all(|f| f.is_dir()
            || f.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with(&longer.0)),
        "{files:#?}"
    );
    let theirs = longer.files();
    let has = |ending: &str| theirs.iter().any(|f| f.to_string_lossy().ends_with(ending));
    assert!(
        has(".global_mgmt") && has(".rendezvous1") && has("_observer.claim"),
        "{theirs:#?}"
    );
    kept.stop();
    assert!(longer.files().is_empty(), "{:#?}", longer.files());
}
