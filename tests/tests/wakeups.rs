//! Who wakes whom, across processes (`wire::rendezvous`): a real `serve` and the shim notify each
//! other only while the other may sleep, a shim of an earlier version (whose frames do not say
//! that it counts its sleeps) still gets a wake-up for every answer, and two sides that both sleep
//! on their events never lose one.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ipc;
use system_tests::{Service, Setup, Sitl, count};
use wire::services::ServiceNames;
use wire::{Frame, FrameStamp, Transport};

fn frame(k: u32) -> Frame {
    Frame {
        frame_count: k,
        time_us: 1_000_000 + u64::from(k) * 833,
        pwm_count: 16,
        ..Frame::EMPTY
    }
}

/// Notifications waiting on `listener`, taken.
fn pending(listener: &Listener<ipc::Service>) -> usize {
    let mut n = 0;
    listener.try_wait(|_| n += 1).unwrap();
    n
}

#[test]
fn a_spinning_service_and_its_shim_exchange_no_wake_up_but_an_older_shim_gets_every_one() {
    let setup = Setup::new("rdvspin");
    let service = Service::start(&setup, &["--wait", "spin"]);
    let transport = Transport::new(Some(&setup.0)).unwrap();
    let names = ServiceNames::for_instance(0);
    let frames_ready = transport.listener(&names.frames_ready).unwrap();
    let residuals_ready = transport.listener(&names.residuals_ready).unwrap();

    // the shim of this version: the service polls, and so does the shim (spin_us is 0, but the
    // service said it spins), so neither notifies
    let mut sitl = Sitl::open(&setup.0);
    for k in 1..=300 {
        assert!(sitl.publish(&frame(k)));
        assert!(sitl.wait(k, 2_000_000).is_some(), "frame {k} answered");
    }
    assert_eq!(sitl.stats().timeouts, 0);
    assert_eq!(pending(&frames_ready), 0, "the shim woke a polling service");
    assert_eq!(
        pending(&residuals_ready),
        0,
        "the service woke a polling shim"
    );

    // a shim of an earlier version, once this one has gone (the service answers one SITL per
    // instance): its stamps carry no flags; it reads every answer from a wake-up (iceoryx2
    // keeps one pending flag per event, so each is looked for in turn)
    drop(sitl);
    let publisher = transport.publisher(wire::Frames, 0).unwrap();
    let answers = transport.subscriber(wire::Residuals, 0).unwrap();
    for k in 1..=50u32 {
        let mut sample = publisher.loan_uninit().unwrap();
        *sample.user_header_mut() = FrameStamp::now(42, u64::from(k), 0);
        sample.write_payload(frame(1000 + k)).send().unwrap();
        let started = Instant::now();
        let within = |what: &str| {
            assert!(
                started.elapsed() < Duration::from_secs(5),
                "frame {k}: no {what}"
            );
            std::hint::spin_loop();
        };
        loop {
            match answers.receive().unwrap() {
                Some(r) if r.link == 42 && r.sequence == u64::from(k) => break,
                Some(_) => {}
                None => within("answer"),
            }
        }
        while pending(&residuals_ready) == 0 {
            within("wake-up");
        }
    }
    let report = service.stop();
    assert_eq!(count(&report, "frames"), 350, "{report}");
}

#[test]
fn two_sleeping_sides_never_lose_a_wake_up() {
    // both sides sleep on their events at once: the service blocks, and the shim sleeps at once
    // (spin_us 0); a lost wake-up would cost a frame the shim's whole timeout
    let setup = Setup::new("rdvblock");
    let service = Service::start(&setup, &["--wait", "block"]);
    let mut sitl = Sitl::open(&setup.0);
    let frames = 3000;
    // a wake-up the service loses costs its frame the service's longest sleep (50 ms), one the
    // shim loses its timeout: a few such frames are the VM's stalls, a broken handshake makes
    // them the rule
    let mut slow = 0;
    for k in 1..=frames {
        let started = Instant::now();
        assert!(sitl.publish(&frame(k)));
        assert!(sitl.wait(k, 2_000_000).is_some(), "frame {k} answered");
        if started.elapsed() >= Duration::from_millis(45) {
            slow += 1;
            assert!(slow <= 5, "{slow} of {k} round trips took 45 ms or more");
        }
    }
    let stats = sitl.stats();
    assert_eq!(stats.timeouts, 0);
    assert_eq!(stats.residuals, u64::from(frames));
    let report = service.stop();
    assert_eq!(count(&report, "frames"), u64::from(frames), "{report}");
}

/// CPU time of the calling thread.
fn thread_cpu() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    assert_eq!(
        // SAFETY: `ts` is a valid, writable timespec for the call
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) },
        0
    );
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

#[test]
fn a_killed_spinning_service_leaves_no_shim_spinning() {
    // the mark of a spinning service outlives its kill; a shim whose frames no service receives
    // must sleep out its wait, not poll through it
    let setup = Setup::new("rdvdead");
    let mut service = Service::start(&setup, &["--wait", "spin"]);
    service.signal(libc::SIGKILL);
    service.child.0.wait().unwrap();
    let mut sitl = Sitl::open(&setup.0);
    assert!(!sitl.publish(&frame(1)), "nobody receives frames");
    let before = thread_cpu();
    assert!(sitl.wait(1, 300_000).is_none());
    let spent = thread_cpu() - before;
    assert!(
        spent < Duration::from_millis(100),
        "a 300 ms wait for a dead service took {spent:?} of CPU"
    );
}
