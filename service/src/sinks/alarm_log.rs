//! Each alarm's raise (a warning) and clear (information) in the service's log, as it is decided.

use std::io;

use wire::Alarm;

use crate::answer::Answer;
use crate::sinks::Sink;

/// Logs the alarm events of every answer: `alarm raised: gps at 60.026 s (frame 72060), jump of
/// gps_step_n at 9.10 (threshold 4.00)`.
#[derive(Debug, Default)]
pub struct AlarmLog;

impl Sink for AlarmLog {
    fn take(&mut self, answer: &Answer<'_>) -> io::Result<()> {
        for event in answer.processed.events() {
            let class = Alarm::in_bits(event.alarm)
                .next()
                .map_or("unknown", Alarm::name);
            let (t, frame) = (event.time_us as f64 * 1e-6, event.frame_count);
            if event.raised == 1 {
                let why = event.evidence_after(", ");
                tracing::warn!("alarm raised: {class} at {t:.3} s (frame {frame}){why}");
            } else {
                tracing::info!("alarm cleared: {class} at {t:.3} s (frame {frame})");
            }
        }
        Ok(())
    }
}
