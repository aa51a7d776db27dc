//! Streaming rainflow cycle counting per ASTM E1049-85 §5.4.4.
//!
//! Samples go through three stages, all incremental and with memory independent of the signal
//! length:
//!
//! 1. **Turning points** (ASTM §3.2.10 peaks/valleys): a sample equal to the previous one is not a
//!    turning point; a plateau counts once; monotone intermediate samples are dropped.
//! 2. **Hysteresis gate** (in the signal's units): a reversal is accepted only once the signal has
//!    moved back from the running extreme by *more than* `hysteresis`; smaller excursions are
//!    filtered out. `0` disables the gate (any strict reversal counts).
//! 3. **Counting**: the three-point rule of §5.4.4 (range `X` = latest, `Y` = previous; if
//!    `X ≥ Y` count `Y`) in its streaming four-point form: `Y` is counted as one full cycle
//!    when `X ≥ Y` and the range `Z` before it satisfies `Z ≥ Y`. Where ASTM's rule meets the
//!    history's starting point (`Y` contains it) ASTM emits a half cycle and drops the start;
//!    here those reversals stay in the residue and at [`Rainflow::finish`] with
//!    [`ResidueMode::Half`] every consecutive range of the residue is counted as a half cycle.
//!    This reproduces ASTM's counts per (range, mean) exactly (verified against a literal
//!    ASTM implementation in `tests/models/rainflow.rs`), with one difference of form: where ASTM
//!    records two back-to-back half cycles of the same range and mean next to the starting
//!    point (`Z = Y`, e.g. every cycle of a constant-amplitude sine), they are emitted as one
//!    full cycle. Damage and histograms are identical; this is what keeps the residue bounded.
//!
//! **Residue bound.** After counting, the residue is a monotone envelope: its consecutive
//! ranges first strictly increase, then strictly decrease (a diverging then converging spiral).
//! It always holds the global maximum and minimum. For data quantized to a step `q` with span
//! `R` (e.g. an ADC) it holds at most `2·R/q + 2` reversals; for arbitrary `f64` data its length
//! is not bounded in theory (in practice it grows like the logarithm of the number of
//! reversals). It is capped at [`Rainflow::DEFAULT_MAX_RESIDUE`] reversals (or the limit given
//! to [`Rainflow::with_max_residue`]); on overflow the oldest reversal is released by counting
//! its range as a half cycle (as ASTM does for a starting point) and
//! [`Rainflow::dropped_reversals`] is incremented.

use thiserror::Error;

/// One counted cycle or half cycle, between reversals `from` and `to`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cycle {
    /// `|from − to|`.
    pub range: f64,
    /// `(from + to) / 2`.
    pub mean: f64,
    /// `1.0` for a full cycle, `0.5` for a half cycle.
    pub count: f64,
    /// First reversal of the range (in signal order).
    pub from: f64,
    /// Second reversal of the range.
    pub to: f64,
}

impl Cycle {
    fn new(from: f64, to: f64, count: f64) -> Self {
        Self {
            range: (from - to).abs(),
            mean: (from + to) / 2.0,
            count,
            from,
            to,
        }
    }

    /// Larger of the two reversals.
    pub fn max(&self) -> f64 {
        self.from.max(self.to)
    }

    /// Smaller of the two reversals.
    pub fn min(&self) -> f64 {
        self.from.min(self.to)
    }
}

/// How the residue (unclosed reversals) is counted at [`Rainflow::finish`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ResidueMode {
    /// ASTM E1049-85 §5.4.4: each remaining range is a half cycle.
    Half,
    /// The block is taken as repeated end to end: the residue is rotated to start at its
    /// maximum and counted again closed on itself, so every cycle is a full one (per-block
    /// counts of a long repetition of the block; used for "blocks to failure").
    Repeat,
}

/// Errors from building a [`Rainflow`] counter.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RainflowError {
    /// `hysteresis` must be finite and `≥ 0`.
    #[error("rainflow: hysteresis must be finite and >= 0, got {0}")]
    InvalidHysteresis(f64),
    /// The residue limit must allow at least 4 reversals.
    #[error("rainflow: max_residue must be >= 4, got {0}")]
    InvalidMaxResidue(usize),
}

/// Direction of the pending excursion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Dir {
    /// No reversal established yet (constant signal or within the gate).
    Unknown,
    Rising,
    Falling,
}

/// Streaming rainflow counter. `Clone` takes a snapshot (e.g. to finish a running count).
#[derive(Clone, Debug)]
pub struct Rainflow {
    hysteresis: f64,
    max_residue: usize,
    /// Confirmed reversals not yet closed, plus — when `dir != Unknown` — the pending running
    /// extreme as the last element.
    stack: Vec<f64>,
    dir: Dir,
    /// Running min / max while `dir == Unknown`.
    first_min: f64,
    first_max: f64,
    started: bool,
    turning_points: u64,
    dropped: u64,
    rejected: u64,
}

impl Rainflow {
    /// Default residue cap (reversals). 80 KiB of `f64`.
    pub const DEFAULT_MAX_RESIDUE: usize = 10_000;

    /// A counter with hysteresis gate `hysteresis` (signal units, `0` = off).
    pub fn new(hysteresis: f64) -> Result<Self, RainflowError> {
        Self::with_max_residue(hysteresis, Self::DEFAULT_MAX_RESIDUE)
    }

    /// As [`Rainflow::new`] with an explicit residue cap (`≥ 4`).
    pub fn with_max_residue(hysteresis: f64, max_residue: usize) -> Result<Self, RainflowError> {
        if !hysteresis.is_finite() || hysteresis < 0.0 {
            return Err(RainflowError::InvalidHysteresis(hysteresis));
        }
        if max_residue < 4 {
            return Err(RainflowError::InvalidMaxResidue(max_residue));
        }
        Ok(Self {
            hysteresis,
            max_residue,
            stack: Vec::with_capacity(64),
            dir: Dir::Unknown,
            first_min: 0.0,
            first_max: 0.0,
            started: false,
            turning_points: 0,
            dropped: 0,
            rejected: 0,
        })
    }

    /// Feed one sample. Closed full cycles are passed to `on_cycle` as soon as they close.
    /// Non-finite samples are counted ([`Rainflow::rejected_samples`]) and skipped.
    #[inline]
    pub fn push(&mut self, x: f64, on_cycle: &mut impl FnMut(Cycle)) {
        if !x.is_finite() {
            self.rejected += 1;
            return;
        }
        match self.dir {
            Dir::Rising => {
                // `stack` is non-empty whenever dir != Unknown.
                let top = self.stack.len() - 1;
                let extreme = self.stack[top];
                if x > extreme {
                    self.stack[top] = x;
                } else if extreme - x > self.hysteresis {
                    self.confirm(x, Dir::Falling, on_cycle);
                }
            }
            Dir::Falling => {
                let top = self.stack.len() - 1;
                let extreme = self.stack[top];
                if x < extreme {
                    self.stack[top] = x;
                } else if x - extreme > self.hysteresis {
                    self.confirm(x, Dir::Rising, on_cycle);
                }
            }
            Dir::Unknown => self.push_first(x),
        }
    }

    #[cold]
    fn push_first(&mut self, x: f64) {
        if !self.started {
            self.started = true;
            self.first_min = x;
            self.first_max = x;
            return;
        }
        if x > self.first_max {
            self.first_max = x;
            if x - self.first_min > self.hysteresis {
                self.stack.push(self.first_min);
                self.stack.push(x);
                self.turning_points += 1;
                self.dir = Dir::Rising;
            }
        } else if x < self.first_min {
            self.first_min = x;
            if self.first_max - x > self.hysteresis {
                self.stack.push(self.first_max);
                self.stack.push(x);
                self.turning_points += 1;
                self.dir = Dir::Falling;
            }
        }
    }

    /// The pending extreme (stack top) is a reversal: count, then start a new excursion at `x`.
    fn confirm(&mut self, x: f64, dir: Dir, on_cycle: &mut impl FnMut(Cycle)) {
        self.turning_points += 1;
        self.count(on_cycle);
        if self.stack.len() >= self.max_residue {
            // Release the oldest reversal as a half cycle (ASTM starting-point rule).
            let c = Cycle::new(self.stack[0], self.stack[1], 0.5);
            self.stack.remove(0);
            self.dropped += 1;
            on_cycle(c);
        }
        self.stack.push(x);
        self.dir = dir;
    }

    /// Four-point rule on the top of the stack (the top is a reversal): count `Y` if
    /// `X ≥ Y ≤ Z`.
    #[inline]
    fn count(&mut self, on_cycle: &mut impl FnMut(Cycle)) {
        let s = &mut self.stack;
        while s.len() >= 4 {
            let n = s.len();
            let x = (s[n - 1] - s[n - 2]).abs();
            let y = (s[n - 2] - s[n - 3]).abs();
            let z = (s[n - 3] - s[n - 4]).abs();
            if x >= y && z >= y {
                on_cycle(Cycle::new(s[n - 3], s[n - 2], 1.0));
                let last = s[n - 1];
                s.truncate(n - 3);
                s.push(last);
            } else {
                break;
            }
        }
    }

    /// Unclosed reversals in signal order. Once the first reversal is established (the signal
    /// has moved by more than the hysteresis) the last element is the pending running extreme
    /// (the latest sample's excursion, not yet confirmed as a reversal); before that it is empty.
    pub fn residue(&self) -> &[f64] {
        &self.stack
    }

    /// The pending excursion as `(direction, running extreme)`, direction `+1.0` rising or
    /// `−1.0` falling; `None` until the first reversal is established. With `d` the direction
    /// and `e` the extreme, a finite sample `x` with `d·x > d·e` only moves the extreme
    /// ([`Rainflow::extend_pending`]) and one with `d·(e − x) ≤ hysteresis` changes nothing:
    /// only the other samples need [`Rainflow::push`]. This lets a vectorised caller
    /// ([`crate::sweep`]) keep the extreme in a register and call `push` only near reversals.
    pub fn pending(&self) -> Option<(f64, f64)> {
        let top = *self.stack.last()?;
        match self.dir {
            Dir::Rising => Some((1.0, top)),
            Dir::Falling => Some((-1.0, top)),
            Dir::Unknown => None,
        }
    }

    /// Sets the pending running extreme to `x`: what [`Rainflow::push`] does with a sample
    /// beyond the extreme in the pending direction (see [`Rainflow::pending`]). No-op before the
    /// first reversal.
    #[inline]
    pub fn extend_pending(&mut self, x: f64) {
        if self.dir != Dir::Unknown {
            if let Some(top) = self.stack.last_mut() {
                *top = x;
            }
        }
    }

    /// Confirmed turning points (reversals) so far, including the starting one; the pending
    /// extreme is not included.
    pub fn turning_points(&self) -> u64 {
        self.turning_points
    }

    /// Reversals released from a full residue (see the module docs), counted as half cycles.
    pub fn dropped_reversals(&self) -> u64 {
        self.dropped
    }

    /// Non-finite samples skipped.
    pub fn rejected_samples(&self) -> u64 {
        self.rejected
    }

    /// The hysteresis gate.
    pub fn hysteresis(&self) -> f64 {
        self.hysteresis
    }

    /// End of the history: the pending extreme becomes the last reversal, then the residue is
    /// counted according to `mode`.
    pub fn finish(mut self, mode: ResidueMode, on_cycle: &mut impl FnMut(Cycle)) {
        if self.dir == Dir::Unknown {
            return;
        }
        self.count(on_cycle);
        match mode {
            ResidueMode::Half => {
                for w in self.stack.windows(2) {
                    on_cycle(Cycle::new(w[0], w[1], 0.5));
                }
            }
            ResidueMode::Repeat => count_repeated(&self.stack, self.hysteresis, on_cycle),
        }
    }
}

/// Count a residue as a block repeated end to end: rotate to start at its (first) maximum,
/// close it on itself, and apply the ASTM three-point rule with every range counted as a full
/// cycle (starting at the absolute maximum, `Y` can only contain the start when the sequence
/// returns to that maximum, which closes the last cycle). The hysteresis gate is applied to
/// the reversals created at the junction (end of block → start of block).
fn count_repeated(residue: &[f64], hysteresis: f64, on_cycle: &mut impl FnMut(Cycle)) {
    if residue.len() < 2 {
        return;
    }
    let mut k = 0;
    for (i, &v) in residue.iter().enumerate() {
        if v > residue[k] {
            k = i;
        }
    }
    let rotated = residue[k..].iter().chain(residue[..=k].iter()).copied();
    let mut s: Vec<f64> = Vec::with_capacity(residue.len() + 1);
    for v in rotated {
        // Keep only reversals across the junction (end of block → start of block).
        match s.len() {
            0 => s.push(v),
            _ if v == s[s.len() - 1] => continue,
            1 if (v - s[0]).abs() > hysteresis => s.push(v),
            1 => continue,
            n => {
                let rising_before = s[n - 1] > s[n - 2];
                let rising_now = v > s[n - 1];
                if rising_before == rising_now {
                    s[n - 1] = v;
                } else if (v - s[n - 1]).abs() > hysteresis {
                    s.push(v);
                } else {
                    // A reversal across the junction within the gate: filtered, as in `push`.
                    continue;
                }
            }
        }
        while s.len() >= 3 {
            let n = s.len();
            let x = (s[n - 1] - s[n - 2]).abs();
            let y = (s[n - 2] - s[n - 3]).abs();
            if x < y {
                break;
            }
            on_cycle(Cycle::new(s[n - 3], s[n - 2], 1.0));
            let last = s[n - 1];
            s.truncate(n - 3);
            s.push(last);
        }
    }
}

crate::named::named!(ResidueMode { Half => "half", Repeat => "repeat" });
