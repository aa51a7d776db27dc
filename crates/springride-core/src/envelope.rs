//! A bounded min/max envelope of a signal, for plotting a segment's time history without
//! storing it: samples are grouped into bins of `per_bin` samples; when the bin count would
//! pass `max_bins`, neighbouring bins merge and `per_bin` doubles. Memory: ≤ `max_bins` bins,
//! whatever the signal length; every sample's extreme is kept in its bin's min/max.

/// One bin: time of its first sample, min and max.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bin {
    pub t_s: f64,
    pub min: f64,
    pub max: f64,
}

/// Streaming min/max envelope.
#[derive(Debug, Clone)]
pub struct Envelope {
    bins: Vec<Bin>,
    per_bin: u64,
    in_bin: u64,
    max_bins: usize,
}

impl Envelope {
    /// An envelope of at most `max_bins` bins (≥ 2).
    pub fn new(max_bins: usize) -> Self {
        Envelope {
            bins: Vec::with_capacity(max_bins.max(2)),
            per_bin: 1,
            in_bin: 0,
            max_bins: max_bins.max(2),
        }
    }

    /// Add a sample at time `t_s`. Inlined: a sample into the open bin (all but one in
    /// `per_bin`) is two compares and a count; opening a bin is out of line.
    #[inline]
    pub fn push(&mut self, t_s: f64, x: f64) {
        if self.in_bin == 0 {
            self.open_bin(t_s, x);
        } else {
            self.add_to_last(x);
        }
    }

    /// [`Self::push`] when no bin is open: a new bin (merging pairs first if there are
    /// `max_bins`).
    #[inline(never)]
    fn open_bin(&mut self, t_s: f64, x: f64) {
        if self.bins.len() == self.max_bins {
            self.merge_pairs();
            // The last (merged) bin may still have room.
            if self.in_bin > 0 {
                self.add_to_last(x);
                return;
            }
        }
        self.bins.push(Bin {
            t_s,
            min: x,
            max: x,
        });
        self.in_bin = 1;
        if self.in_bin == self.per_bin {
            self.in_bin = 0;
        }
    }

    /// Always inlined (a hint alone left it a call per sample in `push`'s callers).
    #[inline(always)]
    fn add_to_last(&mut self, x: f64) {
        let last = self.bins.last_mut().expect("a bin is open");
        last.min = last.min.min(x);
        last.max = last.max.max(x);
        self.in_bin += 1;
        if self.in_bin == self.per_bin {
            self.in_bin = 0;
        }
    }

    fn merge_pairs(&mut self) {
        let merged: Vec<Bin> = self
            .bins
            .chunks(2)
            .map(|c| Bin {
                t_s: c[0].t_s,
                min: c.iter().map(|b| b.min).fold(f64::INFINITY, f64::min),
                max: c.iter().map(|b| b.max).fold(f64::NEG_INFINITY, f64::max),
            })
            .collect();
        // All bins were full (we only merge when a new bin is needed), so merged bins hold
        // 2·per_bin samples, except an odd last one, which holds per_bin and stays open.
        let odd = self.bins.len() % 2 == 1;
        self.bins = merged;
        self.per_bin *= 2;
        self.in_bin = if odd { self.per_bin / 2 } else { 0 };
    }

    /// The bins so far.
    pub fn bins(&self) -> &[Bin] {
        &self.bins
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_and_keeps_every_extreme() {
        let mut e = Envelope::new(100);
        let n = 100_003;
        let x = |i: usize| ((i * 7919) % 1013) as f64 - 500.0;
        for i in 0..n {
            e.push(i as f64, x(i));
        }
        assert!(e.bins().len() <= 100);
        let gmin = (0..n).map(x).fold(f64::INFINITY, f64::min);
        let gmax = (0..n).map(x).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(
            e.bins().iter().map(|b| b.min).fold(f64::INFINITY, f64::min),
            gmin
        );
        assert_eq!(
            e.bins()
                .iter()
                .map(|b| b.max)
                .fold(f64::NEG_INFINITY, f64::max),
            gmax
        );
        // Bins are contiguous in time and each bin's extremes are those of its samples.
        let b = e.bins();
        for w in b.windows(2) {
            assert!(w[1].t_s > w[0].t_s);
            let (lo, hi) = (w[0].t_s as usize, w[1].t_s as usize);
            let mn = (lo..hi).map(x).fold(f64::INFINITY, f64::min);
            let mx = (lo..hi).map(x).fold(f64::NEG_INFINITY, f64::max);
            assert_eq!((w[0].min, w[0].max), (mn, mx), "bin at {lo}");
        }
    }
}
