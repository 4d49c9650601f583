//! The detector's alarms as the service publishes, logs and writes them: the raise and clear
//! events of a frame ([`events`]), and the names of the alarms standing ([`names`]).

use observer::detection::FaultClass;
use observer::detection::detector::Decision;
use wire::{Alarm, AlarmEvent, Residual};

/// The wire's bit of a class (the same position in both enumerations; a test holds them equal).
pub fn bit(class: FaultClass) -> u64 {
    Alarm::ALL[class as usize].bit()
}

/// The events of one frame's decision: the clear first, then the raise.
pub fn events(residual: &Residual, decision: &Decision) -> impl Iterator<Item = AlarmEvent> {
    let event = |class: FaultClass, raised: bool| AlarmEvent {
        instance: residual.instance,
        frame_count: residual.frame_count,
        time_us: residual.time_us,
        alarm: bit(class),
        raised: u32::from(raised),
        reserved: 0,
        alarms: residual.alarms,
    };
    decision
        .cleared
        .map(|c| event(c, false))
        .into_iter()
        .chain(decision.raised.map(|c| event(c, true)))
}

/// The alarms standing in `alarms`, as `gps+baro` (`-` for none).
pub fn names(alarms: u64) -> String {
    let names: Vec<&str> = FaultClass::in_bits(alarms).map(FaultClass::name).collect();
    if names.is_empty() {
        "-".to_owned()
    } else {
        names.join("+")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_detector_and_the_wire_agree_on_every_bit() {
        assert_eq!(FaultClass::ALL.len(), Alarm::ALL.len());
        for class in FaultClass::ALL {
            assert_eq!(class.bit(), bit(class), "{class}");
        }
        assert_eq!(names(0), "-");
        assert_eq!(
            names(Alarm::Gps.bit() | Alarm::Actuator.bit()),
            "gps+actuator"
        );
    }

    #[test]
    fn a_frame_that_moves_the_alarm_gives_its_clear_then_its_raise() {
        let mut r = Residual::pending(2, 7, 1000);
        r.alarms = Alarm::Baro.bit();
        let d = Decision::between(Some(FaultClass::Gps), Some(FaultClass::Baro));
        let e: Vec<AlarmEvent> = events(&r, &d).collect();
        assert_eq!(e.len(), 2);
        assert_eq!((e[0].alarm, e[0].raised), (Alarm::Gps.bit(), 0));
        assert_eq!((e[1].alarm, e[1].raised), (Alarm::Baro.bit(), 1));
        assert!(
            e.iter()
                .all(|e| e.instance == 2 && e.frame_count == 7 && e.alarms == r.alarms)
        );
        assert_eq!(events(&r, &Decision::default()).count(), 0);
    }
}
