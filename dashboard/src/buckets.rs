//! Time buckets of many channels at once: per channel, the minimum, the maximum and the last
//! finite value of the samples whose time falls in the bucket, and how many there were.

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
    /// Its start, us (a multiple of the bucket width).
    pub start_us: u64,
    /// Time of the last sample in it, us.
    pub last_us: u64,
    /// Per channel.
    pub spans: [Span; N],
}

/// Gathers samples of `N` channels into buckets of a fixed width; no allocation.
#[derive(Debug, Clone)]
pub struct Buckets<const N: usize> {
    width_us: u64,
    open: Option<Bucket<N>>,
}

impl<const N: usize> Buckets<N> {
    /// Buckets `width_us` wide (at least 1 us).
    pub fn new(width_us: u64) -> Buckets<N> {
        Buckets {
            width_us: width_us.max(1),
            open: None,
        }
    }

    /// Takes one sample at `time_us`; returns the bucket it closed, if it fell in a later one.
    /// A time before the open bucket (a restarted simulation) closes it too and starts again.
    pub fn push(&mut self, time_us: u64, values: &[f64; N]) -> Option<Bucket<N>> {
        let start_us = time_us - time_us % self.width_us;
        let closed = match self.open {
            Some(b) if b.start_us == start_us => None,
            other => {
                self.open = Some(Bucket {
                    start_us,
                    last_us: time_us,
                    spans: [Span::EMPTY; N],
                });
                other
            }
        };
        let open = self.open.as_mut().expect("opened above");
        open.last_us = time_us;
        for (span, v) in open.spans.iter_mut().zip(values) {
            span.add(*v);
        }
        closed
    }

    /// Closes the open bucket now (a pause, the end of a stream).
    pub fn flush(&mut self) -> Option<Bucket<N>> {
        self.open.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_one_frame_spike_survives_its_bucket_and_nan_is_skipped() {
        // 1200 Hz frames into 1/30 s buckets: 40 frames each
        let mut b = Buckets::<2>::new(33_333);
        let mut closed = Vec::new();
        for k in 0..400u64 {
            let t = k * 1_000_000 / 1200;
            let spike = if k == 57 { 9.0 } else { 0.01 * (k % 7) as f64 };
            let gap = if k % 2 == 0 { f64::NAN } else { -1.0 };
            closed.extend(b.push(t, &[spike, gap]));
        }
        closed.extend(b.flush());
        assert_eq!(
            closed.len(),
            10,
            "400 frames are a third of a second: ten buckets"
        );
        assert!(
            closed.iter().all(|c| c.spans[0].count == 40),
            "40 frames each"
        );
        let total: u32 = closed.iter().map(|c| c.spans[0].count).sum();
        assert_eq!(total, 400, "every sample in exactly one bucket");
        let with_spike: Vec<_> = closed.iter().filter(|c| c.spans[0].max == 9.0).collect();
        assert_eq!(with_spike.len(), 1);
        let t57 = 57 * 1_000_000 / 1200;
        assert!((with_spike[0].start_us..with_spike[0].start_us + 33_333).contains(&t57));
        assert!(
            closed
                .iter()
                .all(|c| c.spans[1].min == -1.0 && c.spans[1].max == -1.0)
        );
        assert!(
            closed
                .iter()
                .all(|c| c.spans[1].count * 2 <= c.spans[0].count + 1)
        );
        // buckets are in time order, each starting on a multiple of the width
        assert!(closed.windows(2).all(|w| w[0].start_us < w[1].start_us));
        assert!(closed.iter().all(|c| c.start_us % 33_333 == 0));
    }

    #[test]
    fn a_restart_closes_the_open_bucket_and_an_empty_channel_reads_nan() {
        let mut b = Buckets::<1>::new(1000);
        assert_eq!(b.push(5_500, &[1.0]), None);
        let closed = b.push(200, &[2.0]).expect("time went back");
        assert_eq!((closed.start_us, closed.spans[0].last), (5_000, 1.0));
        let empty = Buckets::<1>::new(1000).push(0, &[f64::NAN]);
        assert_eq!(empty, None);
        let mut b = Buckets::<1>::new(1000);
        b.push(0, &[f64::INFINITY]);
        let only = b.flush().unwrap();
        assert!(only.spans[0].min.is_nan() && only.spans[0].count == 0);
    }
}
