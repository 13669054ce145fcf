//! An allocation-free latency histogram, measured the way cyclictest
//! measures: 1 us bins up to 10 ms, an overflow count beyond, and the exact
//! maximum.

/// Number of 1 us bins.
pub const BINS: usize = 10_000;

/// Durations in 1 us bins. Recording never allocates; the bins are
/// allocated once, at construction.
#[derive(Debug, Clone)]
pub struct Histogram {
    bins: Box<[u64; BINS]>,
    overflow: u64,
    count: u64,
    max_ns: u64,
    sum_ns: u128,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// An empty histogram.
    pub fn new() -> Self {
        Self {
            bins: Box::new([0; BINS]),
            overflow: 0,
            count: 0,
            max_ns: 0,
            sum_ns: 0,
        }
    }

    /// Records one duration, ns.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        let us = (ns / 1000) as usize;
        match self.bins.get_mut(us) {
            Some(bin) => *bin += 1,
            None => self.overflow += 1,
        }
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns += u128::from(ns);
    }

    /// How many durations were recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The largest duration recorded, ns (0 when empty).
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// The mean, ns (0 when empty).
    pub fn mean_ns(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum_ns as f64 / self.count as f64
        }
    }

    /// How many durations were 10 ms or longer.
    pub fn overflow(&self) -> u64 {
        self.overflow
    }

    /// The `p`-quantile (0 to 1) in us: the upper edge of the bin that holds
    /// it, capped at the exact maximum (as cyclictest reports). Beyond the
    /// bins it is the maximum.
    pub fn quantile_us(&self, p: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((p.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let max_us = self.max_ns as f64 / 1000.0;
        let mut seen = 0;
        for (us, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return ((us + 1) as f64).min(max_us);
            }
        }
        max_us
    }

    /// Several quantiles (each 0 to 1, ascending) in one pass, us, as
    /// [`Self::quantile_us`] gives them.
    pub fn quantiles_us<const N: usize>(&self, ps: [f64; N]) -> [f64; N] {
        let mut out = [0.0; N];
        if self.count == 0 {
            return out;
        }
        let max_us = self.max_ns as f64 / 1000.0;
        let ranks = ps.map(|p| ((p.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1));
        let mut next = 0;
        let mut seen = 0;
        for (us, n) in self.bins.iter().enumerate() {
            seen += n;
            while next < N && seen >= ranks[next] {
                out[next] = ((us + 1) as f64).min(max_us);
                next += 1;
            }
            if next == N {
                return out;
            }
        }
        for o in &mut out[next..] {
            *o = max_us;
        }
        out
    }

    /// Counts in power-of-two microsecond bins: bin 0 is below 1 us, bin i
    /// is [2^(i-1), 2^i) us, the last bin takes everything beyond.
    pub fn log2_bins<const N: usize>(&self) -> [u64; N] {
        let mut out = [0u64; N];
        if N == 0 {
            return out;
        }
        for (us, n) in self.bins.iter().enumerate() {
            if *n == 0 {
                continue;
            }
            let bin = if us == 0 {
                0
            } else {
                (usize::BITS - us.leading_zeros()) as usize
            };
            out[bin.min(N - 1)] += n;
        }
        out[N - 1] += self.overflow;
        out
    }

    /// Forgets everything recorded.
    pub fn clear(&mut self) {
        self.bins.fill(0);
        self.overflow = 0;
        self.count = 0;
        self.max_ns = 0;
        self.sum_ns = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_follow_the_recorded_distribution() {
        let mut h = Histogram::new();
        for us in 0..1000u64 {
            h.record(us * 1000 + 500); // 0.5, 1.5, ... 999.5 us
        }
        assert_eq!(h.count(), 1000);
        assert_eq!(h.quantile_us(0.5), 500.0);
        assert_eq!(h.quantile_us(0.99), 990.0);
        assert_eq!(h.quantile_us(1.0), 999.5);
        assert_eq!(h.max_ns(), 999_500);
        assert_eq!(h.quantiles_us([0.5, 0.99, 1.0]), [500.0, 990.0, 999.5]);
    }

    #[test]
    fn overflow_beyond_ten_ms_keeps_the_exact_maximum() {
        let mut h = Histogram::new();
        h.record(2_000);
        h.record(25_000_000);
        assert_eq!(h.overflow(), 1);
        assert_eq!(h.quantile_us(1.0), 25_000.0);
        let bins: [u64; 16] = h.log2_bins();
        assert_eq!(bins[2], 1); // 2 us is in [2, 4)
        assert_eq!(bins[15], 1);
    }
}
