//! Buckets of many channels at once: per channel, the minimum, the maximum and the last finite
//! value of the samples gathered since the bucket opened, and how many there were. The dashboard
//! closes a bucket on each of its ticks (about 30 a second of wall time, whatever the simulation's
//! speed), so that a one-frame spike is drawn however many frames a pixel covers.

/// One channel over one bucket.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// Smallest finite value (NaN when the bucket had none).
    pub min: f64,
    /// Largest finite value (NaN when none).
    pub max: f64,
    /// Last finite value (NaN when none).
    pub last: f64,
    /// Finite samples counted.
    pub count: u32,
}

impl Span {
    const EMPTY: Span = Span {
        min: f64::NAN,
        max: f64::NAN,
        last: f64::NAN,
        count: 0,
    };

    fn add(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        if self.count == 0 {
            (self.min, self.max) = (v, v);
        } else {
            self.min = self.min.min(v);
            self.max = self.max.max(v);
        }
        self.last = v;
        self.count += 1;
    }
}

/// A closed bucket of `N` channels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bucket<const N: usize> {
    /// Time of its first sample, us.
    pub first_us: u64,
    /// Time of its last sample, us.
    pub last_us: u64,
    /// Samples gathered (finite or not).
    pub samples: u32,
    /// Per channel.
    pub spans: [Span; N],
}

/// Gathers samples of `N` channels into the open bucket; no allocation.
#[derive(Debug, Clone, Default)]
pub struct Buckets<const N: usize> {
    open: Option<Bucket<N>>,
}

impl<const N: usize> Buckets<N> {
    /// No bucket open.
    pub fn new() -> Buckets<N> {
        Buckets { open: None }
    }

    /// Takes one sample at `time_us`.
    pub fn push(&mut self, time_us: u64, values: &[f64; N]) {
        let open = self.open.get_or_insert(Bucket {
            first_us: time_us,
            last_us: time_us,
            samples: 0,
            spans: [Span::EMPTY; N],
        });
        open.last_us = time_us;
        open.samples += 1;
        for (span, v) in open.spans.iter_mut().zip(values) {
            span.add(*v);
        }
    }

    /// Closes the open bucket, if a sample opened one.
    pub fn take(&mut self) -> Option<Bucket<N>> {
        self.open.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_one_frame_spike_survives_its_bucket_and_nan_is_skipped() {
        // 1200 Hz frames, a bucket closed every 40 frames (1/30 s)
        let mut b = Buckets::<2>::new();
        let mut closed = Vec::new();
        for k in 0..400u64 {
            let t = k * 1_000_000 / 1200;
            let spike = if k == 57 { 9.0 } else { 0.01 * (k % 7) as f64 };
            let gap = if k % 2 == 0 { f64::NAN } else { -1.0 };
            b.push(t, &[spike, gap]);
            if k % 40 == 39 {
                closed.extend(b.take());
            }
        }
        assert_eq!(b.take(), None, "the last tick closed the last bucket");
        assert_eq!(closed.len(), 10);
        assert!(
            closed
                .iter()
                .all(|c| c.samples == 40 && c.spans[0].count == 40)
        );
        let with_spike: Vec<_> = closed.iter().filter(|c| c.spans[0].max == 9.0).collect();
        assert_eq!(with_spike.len(), 1);
        let t57 = 57 * 1_000_000 / 1200;
        assert!((with_spike[0].first_us..=with_spike[0].last_us).contains(&t57));
        assert_eq!(with_spike[0].spans[0].last, 0.01 * (79 % 7) as f64);
        assert!(
            closed
                .iter()
                .all(|c| c.spans[1].min == -1.0 && c.spans[1].max == -1.0)
        );
        assert!(
            closed.iter().all(|c| c.spans[1].count == 20),
            "NaN is not counted"
        );
        assert!(closed.windows(2).all(|w| w[0].last_us < w[1].first_us));
    }

    #[test]
    fn an_empty_channel_reads_nan() {
        let mut b = Buckets::<1>::new();
        b.push(0, &[f64::INFINITY]);
        let only = b.take().unwrap();
        assert!(only.spans[0].min.is_nan() && only.spans[0].count == 0 && only.samples == 1);
        assert_eq!(b.take(), None);
    }
}
