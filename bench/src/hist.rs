//! Histograms of the monitor and their summaries: latencies in microseconds (or miss distances
//! in millimetres), 1 to 60 000 000, three significant digits.

use hdrhistogram::Histogram;
use serde::Serialize;

/// Percentiles of one histogram, microseconds (or millimetres for misses).
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// An empty histogram of values 1 to 60 000 000 (a minute in µs), three significant digits.
/// Its counts (about 240 kB) are written once here: left as the allocator gives them, their
/// pages become resident only as values first land in each range, so a long-running monitor's
/// memory would creep up with every rarer latency for minutes (bounded, but not flat).
pub fn hist() -> Histogram<u64> {
    let mut h = Histogram::new_with_bounds(1, 60_000_000, 3).expect("valid histogram bounds");
    h.reset();
    h
}

/// Median, 99th percentile and maximum of `h`; zeros when it is empty.
pub fn percentiles(h: &Histogram<u64>) -> Percentiles {
    if h.is_empty() {
        return Percentiles::default();
    }
    Percentiles {
        p50: h.value_at_quantile(0.5) as f64,
        p99: h.value_at_quantile(0.99) as f64,
        max: h.max() as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_histograms_report_zeros() {
        assert_eq!(percentiles(&hist()), Percentiles::default());
        let mut h = hist();
        for v in 1..=100 {
            h.record(v).unwrap();
        }
        let p = percentiles(&h);
        assert_eq!(p.p50 as u64, 50);
        assert_eq!(p.max as u64, 100);
    }
}
