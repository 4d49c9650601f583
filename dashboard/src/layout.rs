//! What a dashboard shows: the measured channels, each with its unit, the panel it is drawn in
//! and the band outside which its residual raises an alarm at once.

use observer::output::{Output, Quantity};
use serde::Serialize;

/// One measured channel as the dashboards describe it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ChannelView {
    /// Its name (`gps_n`).
    pub name: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// The panel it is drawn in: the quantity it reads ([`Output::quantity`]).
    pub panel: &'static str,
    /// The residual's alarm band `[low, high]`, where the detector is calibrated (the step
    /// test's threshold around the calibrated mean).
    pub band: Option<[f64; 2]>,
    /// Its index in the wire's output arrays.
    #[serde(skip)]
    pub index: usize,
}

/// The channels of one SITL instance's dashboard, in the service's order.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The SITL instance.
    pub instance: u32,
    /// The measured channels.
    pub channels: Vec<ChannelView>,
}

impl Layout {
    /// The layout of `measured` channels, with the band `band(channel)` gives each.
    pub fn new(
        instance: u32,
        measured: &[Output],
        band: impl Fn(Output) -> Option<[f64; 2]>,
    ) -> Layout {
        let channels = measured
            .iter()
            .map(|&c| ChannelView {
                name: c.name(),
                unit: c.unit(),
                panel: c.quantity().name(),
                band: band(c),
                index: c.index(),
            })
            .collect();
        Layout { instance, channels }
    }
}

/// The panels in the order the page draws them: the quantities the channels read.
pub const PANELS: [&str; 5] = [
    Quantity::ALL[0].name(),
    Quantity::ALL[1].name(),
    Quantity::ALL[2].name(),
    Quantity::ALL[3].name(),
    Quantity::ALL[4].name(),
];

#[cfg(test)]
mod tests {
    use super::*;
    use observer::output::Sensor;

    #[test]
    fn every_channel_has_a_drawn_panel_and_sensors_keep_their_own() {
        for c in Output::ALL {
            assert!(PANELS.contains(&c.quantity().name()), "{c}");
        }
        assert!(
            Output::ALL
                .iter()
                .filter(|c| c.sensor() == Sensor::Accel)
                .all(|&c| c.quantity() == Quantity::Acceleration)
        );
        let layout = Layout::new(3, Output::SENSORS, |c| {
            (c == Output::GpsN).then_some([-1.0, 1.0])
        });
        assert_eq!(layout.channels.len(), 16);
        assert_eq!(layout.channels[0].band, Some([-1.0, 1.0]));
        assert_eq!(layout.channels[6].name, "baro_alt");
        assert_eq!(layout.channels[6].index, Output::BaroAlt.index());
    }
}
