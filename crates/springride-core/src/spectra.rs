//! Load spectra of the spring force, streamed: the rainflow **from–to** and **range–mean**
//! matrices, **level-crossing** counts and **time-at-level** (ASTM E1049-85 §5.4.4, §5.1.1,
//! §5.1.2), and the **damage-equivalent load**.
//!
//! **Bins.** One grid of width `w` per run ([`SpectrumBins`]), the same for every variant,
//! segment and the drive, so spectra add and compare bin by bin:
//! * *open* (the default): bin `k` holds `[k·w, (k+1)·w)` for every integer `k` the data
//!   reaches (memory grows with the force span, not the signal length; at most
//!   [`SpectrumBins::OPEN_LIMIT`] bins either side of zero, beyond that clamped into the edge);
//! * *fixed*: `bins` bins over `[min, max)`; a force outside is counted as out of range (the
//!   evaluator reports it as an error naming the keys).
//!
//! Ranges are binned from 0 with the same width (bin `k`: `[k·w, (k+1)·w)`). A bin is reported
//! by its centre. Matrices count cycles where they are counted (a full cycle 1, a half 0.5) and
//! keep each cell's Miner damage, summed from the exact cycles, so the matrix's total damage is
//! the chain's damage (to the rounding of a reordered sum).
//!
//! **Level crossings** (ASTM §5.1.1) at the levels `L_k` = the bins' centres, reference `F_ref`
//! (the static spring force by default): for a level `L_k ≥ F_ref` one count each time the
//! force rises past it (`x[i−1] ≤ L_k < x[i]`), for `L_k < F_ref` each time it falls past it
//! (`x[i] < L_k ≤ x[i−1]`). With a reset band `b > 0` (§5.1.2: one count per excursion, the
//! level armed again only by a return through a secondary level), a level above the reference
//! counts again only after the force went below `L_k − b`, a level below only after it went
//! above `L_k + b`. Counted exactly from the signal's turning points (every strict local
//! extreme, no hysteresis): between two of them the signal is monotone, so the levels it
//! crosses are those between them.
//!
//! **Time-at-level**: samples per force bin (× the sample interval = seconds).
//!
//! **Damage-equivalent load** `ΔF_eq = (Σ nᵢ ΔFᵢ^m / N_eq)^(1/m)`: the constant-amplitude force
//! range that does, for a Basquin-type slope `m` (`N ∝ ΔF^−m`), in `N_eq` cycles the damage of
//! the counted cycles; `Σ nᵢ ΔFᵢ^m` is summed from the exact ranges, not the bins.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use crate::rainflow::Cycle;

/// The force grid (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpectrumBins {
    /// Origin of key 0 (the lower edge of the guard bin below a fixed grid; `−OPEN_LIMIT·w`
    /// for the open grid).
    lo: f64,
    width: f64,
    inv_width: f64,
    /// Fixed grid: its bin count (keys `1..=bins`, `0` below and `bins + 1` above it).
    fixed: Option<usize>,
}

impl SpectrumBins {
    /// Bins of an open grid either side of zero.
    pub const OPEN_LIMIT: i64 = 1 << 16;

    /// The open grid of width `width_n` (> 0, finite: the caller validates).
    pub fn open(width_n: f64) -> Self {
        SpectrumBins {
            lo: -(Self::OPEN_LIMIT as f64) * width_n,
            width: width_n,
            inv_width: 1.0 / width_n,
            fixed: None,
        }
    }

    /// `bins` equal bins over `[min_n, max_n)` (`min_n < max_n`, `bins ≥ 1`: the caller
    /// validates).
    pub fn fixed(min_n: f64, max_n: f64, bins: usize) -> Self {
        let width = (max_n - min_n) / bins as f64;
        SpectrumBins {
            lo: min_n - width,
            width,
            inv_width: 1.0 / width,
            fixed: Some(bins),
        }
    }

    /// Bin width, N.
    pub fn width_n(&self) -> f64 {
        self.width
    }

    /// The fixed grid's `(min, max, bins)`; `None` for the open grid.
    pub fn fixed_range(&self) -> Option<(f64, f64, usize)> {
        self.fixed.map(|b| {
            (
                self.lo + self.width,
                self.lo + (b + 1) as f64 * self.width,
                b,
            )
        })
    }

    /// The largest key.
    fn top(&self) -> i64 {
        match self.fixed {
            Some(b) => b as i64 + 1,
            None => 2 * Self::OPEN_LIMIT,
        }
    }

    /// The key of force `x`: `⌊(x − lo)/w⌋` clamped to `0..=top` (one multiply; the cast
    /// saturates and truncates, which is the floor for the non-negative values it keeps).
    #[inline(always)]
    pub fn key(&self, x: f64) -> i64 {
        (((x - self.lo) * self.inv_width) as i64).clamp(0, self.top())
    }

    /// The grid's origin `lo` and `1/w` (for a caller computing [`SpectrumBins::key`] itself).
    #[inline]
    pub fn origin_and_inverse_width(&self) -> (f64, f64) {
        (self.lo, self.inv_width)
    }

    /// Whether `key` is a bin of the grid (not a fixed grid's guard bin).
    #[inline]
    pub fn holds(&self, key: i64) -> bool {
        match self.fixed {
            Some(b) => key >= 1 && key <= b as i64,
            None => true,
        }
    }

    /// Centre of bin `key`, N (the level `L_k` of the level crossings).
    pub fn centre(&self, key: i64) -> f64 {
        self.lo + (key as f64 + 0.5) * self.width
    }

    /// The key of a range `r ≥ 0`: `⌊r/w⌋`.
    #[inline]
    pub fn range_key(&self, r: f64) -> i64 {
        ((r * self.inv_width) as i64).min(self.top())
    }

    /// Centre of range bin `key`, N.
    pub fn range_centre(&self, key: i64) -> f64 {
        (key as f64 + 0.5) * self.width
    }

    /// The keys of the levels (valid bins), clamped to the grid.
    fn level_keys(&self) -> (i64, i64) {
        match self.fixed {
            Some(b) => (1, b as i64),
            None => (0, self.top()),
        }
    }
}

/// A histogram over integer keys, grown on demand (bounded by the keys' span).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dense {
    offset: i64,
    values: Vec<f64>,
}

impl Dense {
    /// Adds `v` at `key`.
    #[inline(always)]
    pub fn add(&mut self, key: i64, v: f64) {
        let i = key.wrapping_sub(self.offset) as usize;
        match self.values.get_mut(i) {
            Some(x) => *x += v,
            None => self.grow_add(key, v),
        }
    }

    #[cold]
    #[inline(never)]
    fn grow_add(&mut self, key: i64, v: f64) {
        if self.values.is_empty() {
            self.offset = key;
            self.values.push(0.0);
        } else if key < self.offset {
            let n = (self.offset - key) as usize;
            self.values.splice(0..0, std::iter::repeat_n(0.0, n));
            self.offset = key;
        } else {
            let n = (key - self.offset) as usize + 1;
            self.values.resize(n, 0.0);
        }
        self.values[(key - self.offset) as usize] += v;
    }

    /// The value at `key` (0 where nothing was added).
    pub fn get(&self, key: i64) -> f64 {
        let i = key.wrapping_sub(self.offset) as usize;
        self.values.get(i).copied().unwrap_or(0.0)
    }

    /// Non-zero `(key, value)` in key order.
    pub fn iter(&self) -> impl Iterator<Item = (i64, f64)> + '_ {
        self.values
            .iter()
            .enumerate()
            .filter(|(_, v)| **v != 0.0)
            .map(|(i, v)| (self.offset + i as i64, *v))
    }

    /// Adds every value of `other`.
    pub fn merge(&mut self, other: &Dense) {
        for (k, v) in other.iter() {
            self.add(k, v);
        }
    }

    /// Sum of the values.
    pub fn total(&self) -> f64 {
        self.values.iter().sum()
    }
}

/// A matrix cell: cycles (half cycles 0.5) and their Miner damage.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cell {
    pub count: f64,
    pub damage: f64,
}

/// A cycle matrix: cells by `(row key, column key)`, read in key order ([`Matrix::iter`]).
///
/// Dense while the keys' span holds at most [`Matrix::DENSE_CELLS`] cells (a cycle's cell is
/// one indexed load, grown to cover each new key; a force's cycles cover a few dozen bins),
/// beyond it a hash map (one multiply per key to hash; sorted when read, once per segment).
/// A cell is held once a cycle was added to it (its count is then > 0); equality compares
/// the held cells.
#[derive(Clone, Debug, Default)]
pub struct Matrix {
    /// The dense grid's first row and column keys, its columns and its cells, row-major.
    row0: i64,
    col0: i64,
    rows: usize,
    cols: usize,
    cells: Vec<Cell>,
    /// The cells once the dense grid would be too large (then the only ones).
    sparse: Option<HashMap<(i64, i64), Cell, BuildHasherDefault<KeyHasher>>>,
}

impl Matrix {
    /// The dense grid's largest size, cells (16 B each).
    pub const DENSE_CELLS: usize = 1 << 12;

    /// The cell at `key`, created empty.
    #[inline]
    fn cell(&mut self, key: (i64, i64)) -> &mut Cell {
        let r = key.0.wrapping_sub(self.row0) as usize;
        let c = key.1.wrapping_sub(self.col0) as usize;
        if r < self.rows && c < self.cols {
            return &mut self.cells[r * self.cols + c];
        }
        self.cell_outside(key)
    }

    /// [`Matrix::cell`] outside the dense grid: grown to cover `key` (with room for half as
    /// many keys again on the side it grew, at least 4, so that a segment's matrices grow a
    /// few times, not once per new key), or the hash map.
    #[cold]
    #[inline(never)]
    fn cell_outside(&mut self, key: (i64, i64)) -> &mut Cell {
        if self.sparse.is_none() {
            // The new (first, last) key of one axis, room where it grew (none if `pad` 0).
            let span = |first: i64, n: usize, k: i64, pad: i64| {
                let last = first + n as i64 - 1;
                let pad = if pad == 0 { 0 } else { (n as i64 / 2).max(pad) };
                match n {
                    0 => (k - pad, k + pad),
                    _ if k < first => (k - pad, last),
                    _ if k > last => (first, k + pad),
                    _ => (first, last),
                }
            };
            for pad in [4, 0] {
                let (r0, r1) = span(self.row0, self.rows, key.0, pad);
                let (c0, c1) = span(self.col0, self.cols, key.1, pad);
                let (nr, nc) = ((r1 - r0 + 1) as usize, (c1 - c0 + 1) as usize);
                if nr.saturating_mul(nc) > Self::DENSE_CELLS {
                    continue;
                }
                let mut cells = vec![Cell::default(); nr * nc];
                for (i, row) in self.cells.chunks_exact(self.cols.max(1)).enumerate() {
                    let at = (self.row0 + i as i64 - r0) as usize * nc + (self.col0 - c0) as usize;
                    cells[at..at + row.len()].copy_from_slice(row);
                }
                (self.row0, self.col0) = (r0, c0);
                (self.rows, self.cols, self.cells) = (nr, nc, cells);
                return self.cell(key);
            }
            let map = self.held().map(|(k, c)| (k, *c)).collect();
            (self.rows, self.cols, self.cells) = (0, 0, Vec::new());
            self.sparse = Some(map);
        }
        let map = self.sparse.as_mut().expect("the hash map");
        map.entry(key).or_default()
    }

    /// The dense grid's held cells in key order.
    fn held(&self) -> impl Iterator<Item = ((i64, i64), &Cell)> + '_ {
        let cols = self.cols.max(1);
        self.cells
            .iter()
            .enumerate()
            .filter(|(_, c)| c.count != 0.0)
            .map(move |(i, c)| {
                let k = (self.row0 + (i / cols) as i64, self.col0 + (i % cols) as i64);
                (k, c)
            })
    }

    /// `(key, cell)` in key order.
    pub fn iter(&self) -> std::vec::IntoIter<((i64, i64), &Cell)> {
        let mut v: Vec<_> = match &self.sparse {
            Some(m) => m.iter().map(|(k, c)| (*k, c)).collect(),
            None => return self.held().collect::<Vec<_>>().into_iter(),
        };
        v.sort_unstable_by_key(|(k, _)| *k);
        v.into_iter()
    }

    /// The cells (in no particular order).
    pub fn values(&self) -> impl Iterator<Item = &Cell> {
        self.iter().map(|(_, c)| c)
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        match &self.sparse {
            Some(m) => m.len(),
            None => self.held().count(),
        }
    }

    /// Whether no cycle was counted.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl PartialEq for Matrix {
    fn eq(&self, o: &Matrix) -> bool {
        self.iter().eq(o.iter())
    }
}

impl<'a> IntoIterator for &'a Matrix {
    type Item = ((i64, i64), &'a Cell);
    type IntoIter = std::vec::IntoIter<((i64, i64), &'a Cell)>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl std::ops::Index<&(i64, i64)> for Matrix {
    type Output = Cell;
    /// The held cell at `key` (panics if none).
    fn index(&self, key: &(i64, i64)) -> &Cell {
        let c = match &self.sparse {
            Some(m) => m.get(key),
            None => {
                let r = key.0.wrapping_sub(self.row0) as usize;
                let c = key.1.wrapping_sub(self.col0) as usize;
                (r < self.rows && c < self.cols).then(|| &self.cells[r * self.cols + c])
            }
        };
        c.filter(|c| c.count != 0.0).expect("a held cell")
    }
}

/// The matrices' key hash: each integer word mixed in by a rotate, xor and one multiply (the
/// FxHash step, rustc's; the keys are small integers, not attacker input).
#[derive(Clone, Copy, Debug, Default)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }

    #[inline]
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x517c_c1b7_2722_0a95);
    }

    #[inline]
    fn write_i64(&mut self, x: i64) {
        self.write_u64(x as u64);
    }

    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }
}

/// Settings of the spectra (the shell's `[analysis.spectra]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpectraParams {
    pub bins: SpectrumBins,
    /// Level-crossing reset band `b`, N (0: none).
    pub reset_band_n: f64,
    /// Damage-equivalent load's slope `m` (> 0).
    pub del_slope: f64,
    /// Damage-equivalent load's cycles `N_eq` (> 0).
    pub del_cycles: f64,
}

/// The cycle spectra of one counter: the matrices, `Σ n ΔF^m` and out-of-range cycles.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleSpectra {
    bins: SpectrumBins,
    del_slope: f64,
    /// (from key, to key) → cell.
    pub from_to: Matrix,
    /// (range key, mean key) → cell.
    pub range_mean: Matrix,
    /// `Σ nᵢ ΔFᵢ^m` over the counted cycles (exact ranges), N^m.
    pub del_sum: f64,
    /// Cycles whose from or to lies outside a fixed grid (counted, not in the matrices).
    pub out_of_range: f64,
}

impl CycleSpectra {
    /// Empty spectra on `p`'s grid.
    pub fn new(p: &SpectraParams) -> Self {
        CycleSpectra {
            bins: p.bins,
            del_slope: p.del_slope,
            from_to: Matrix::default(),
            range_mean: Matrix::default(),
            del_sum: 0.0,
            out_of_range: 0.0,
        }
    }

    /// Adds a counted cycle (force units, N) and its Miner damage.
    pub fn add(&mut self, c: &Cycle, damage: f64) {
        self.del_sum += c.count * c.range.powf(self.del_slope);
        let b = self.bins;
        let (f, t) = (b.key(c.from), b.key(c.to));
        if !(b.holds(f) && b.holds(t)) {
            self.out_of_range += c.count;
            return;
        }
        // Every key first, then the two cells.
        let (r, m) = (b.range_key(c.range), b.key(c.mean));
        for (matrix, key) in [(&mut self.from_to, (f, t)), (&mut self.range_mean, (r, m))] {
            let cell = matrix.cell(key);
            cell.count += c.count;
            cell.damage += damage;
        }
    }

    /// The grid.
    pub fn bins(&self) -> &SpectrumBins {
        &self.bins
    }

    /// Adds another counter's spectra (same grid).
    pub fn merge(&mut self, o: &CycleSpectra) {
        for (m, om) in [
            (&mut self.from_to, &o.from_to),
            (&mut self.range_mean, &o.range_mean),
        ] {
            for (k, c) in om {
                let cell = m.cell(k);
                cell.count += c.count;
                cell.damage += c.damage;
            }
        }
        self.del_sum += o.del_sum;
        self.out_of_range += o.out_of_range;
    }
}

/// `ΔF_eq = (Σ nᵢ ΔFᵢ^m / N_eq)^(1/m)` from `del_sum = Σ nᵢ ΔFᵢ^m`, N (0 without cycles).
pub fn damage_equivalent_load(del_sum: f64, slope: f64, cycles: f64) -> f64 {
    (del_sum / cycles).powf(1.0 / slope)
}

/// Streaming level-crossing counter (see the module docs) with its turning-point detector.
/// `Clone` = snapshot.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelCrossings {
    /// The grid and its level keys for the run ends ([`LevelGrid::first_levels`]).
    grid: LevelGrid,
    reference_n: f64,
    reset_band_n: f64,
    /// The last turning point (or the first sample).
    last: f64,
    /// The pending running extreme.
    ext: f64,
    /// +1 rising, −1 falling, 0 before the signal first moved.
    dir: f64,
    started: bool,
    /// With a reset band: counts per level key. Without: their difference array (a monotone
    /// run crosses a contiguous range of levels, `+1` at its first key and `−1` after its
    /// last; the counts are its prefix sums, [`LevelCrossings::counts`]). Up-crossings are
    /// counted only at levels from `k_ref` up and down-crossings only below it, so one array
    /// holds both.
    counts: Dense,
    /// With a reset band: 1 for a level counted and not armed again.
    disarmed: Dense,
    /// The first level key at or above the reference.
    k_ref: i64,
    /// The last run's end (bits) and its [`first_levels`]: the next run's start.
    end_levels: (u64, i64, i64),
}

impl LevelCrossings {
    /// A counter on `bins` around `reference_n` with reset band `reset_band_n` (N, ≥ 0).
    pub fn new(bins: SpectrumBins, reference_n: f64, reset_band_n: f64) -> Self {
        LevelCrossings {
            grid: LevelGrid::new(bins),
            reference_n,
            reset_band_n,
            last: 0.0,
            ext: 0.0,
            dir: 0.0,
            started: false,
            counts: Dense::default(),
            disarmed: Dense::default(),
            k_ref: first_level(&bins, reference_n, false),
            end_levels: (f64::NAN.to_bits(), 0, 0),
        }
    }

    /// The direction of the pending excursion: +1 rising, −1 falling, 0 before the signal
    /// first moved.
    #[inline]
    pub fn direction(&self) -> f64 {
        self.dir
    }

    /// A reversal at turning point `p`, the signal now at `x` (finite, moving back from `p`),
    /// for a caller that finds the turning points itself (the sweep's lanes): as
    /// [`LevelCrossings::push`] of `x` when the pending extreme is `p` and `x` reverses.
    #[inline]
    pub fn turn(&mut self, p: f64, x: f64) {
        self.run(self.last, p);
        self.last = p;
        self.ext = x;
        self.dir = -self.dir;
    }

    /// Feeds one sample (non-finite: skipped).
    pub fn push(&mut self, x: f64) {
        if !x.is_finite() {
            return;
        }
        if !self.started {
            self.started = true;
            (self.last, self.ext) = (x, x);
            return;
        }
        if self.dir == 0.0 {
            if x != self.ext {
                self.dir = if x > self.ext { 1.0 } else { -1.0 };
                self.ext = x;
            }
        } else if self.dir * x >= self.dir * self.ext {
            self.ext = x;
        } else {
            self.run(self.last, self.ext);
            self.last = self.ext;
            self.ext = x;
            self.dir = -self.dir;
        }
    }

    /// The pending excursion `(direction, extreme)` (as [`crate::rainflow::Rainflow::pending`],
    /// with no hysteresis): a sample `x` with `d·x ≥ d·e` only moves the extreme.
    pub fn pending(&self) -> Option<(f64, f64)> {
        (self.dir != 0.0).then_some((self.dir, self.ext))
    }

    /// Moves the pending extreme to `x` (see [`LevelCrossings::pending`]).
    pub fn extend_pending(&mut self, x: f64) {
        if self.dir != 0.0 {
            self.ext = x;
        }
    }

    /// The monotone run `a → b`: its crossings and, with a reset band, the levels it arms.
    /// Without a reset band, rising: the levels `L ≥ F_ref` with `a ≤ L < b`, falling: those
    /// below `F_ref` with `b < L ≤ a` — contiguous key ranges, added to the difference array.
    #[inline(always)]
    fn run(&mut self, a: f64, b: f64) {
        if self.reset_band_n <= 0.0 {
            self.run_levels(a, b);
        } else {
            self.run_band(a, b);
        }
    }

    /// [`LevelCrossings::run`] without a reset band (inline: the sweep's turning points'
    /// path).
    #[inline(always)]
    fn run_levels(&mut self, a: f64, b: f64) {
        let (a_ge, a_gt) = match self.end_levels {
            (bits, ge, gt) if bits == a.to_bits() => (ge, gt),
            _ => self.grid.first_levels(a),
        };
        let (b_ge, b_gt) = self.grid.first_levels(b);
        self.end_levels = (b.to_bits(), b_ge, b_gt);
        let (k0, k1) = if b > a {
            (a_ge.max(self.k_ref), b_ge)
        } else {
            (b_gt, a_gt.min(self.k_ref))
        };
        if k0 < k1 {
            self.counts.add(k0, 1.0);
            self.counts.add(k1, -1.0);
        }
    }

    /// [`LevelCrossings::run`] with a reset band: level by level.
    #[inline(never)]
    fn run_band(&mut self, a: f64, b: f64) {
        let bins = self.grid.bins;
        let (kmin, kmax) = bins.level_keys();
        let band = self.reset_band_n;
        let keys = |x: f64, y: f64| {
            let (lo, hi) = (x.min(y), x.max(y));
            ((bins.key(lo) - 1).max(kmin), (bins.key(hi) + 1).min(kmax))
        };
        if b > a {
            let (k0, k1) = keys(a, b);
            for k in k0..=k1 {
                let l = bins.centre(k);
                if l >= self.reference_n && a <= l && l < b {
                    self.count(k);
                }
            }
            if band > 0.0 {
                let (k0, k1) = keys(a - band, b - band);
                for k in k0..=k1 {
                    let l = bins.centre(k);
                    if l < self.reference_n && l + band < b {
                        self.arm(k);
                    }
                }
            }
        } else if b < a {
            let (k0, k1) = keys(b, a);
            for k in k0..=k1 {
                let l = bins.centre(k);
                if l < self.reference_n && b < l && l <= a {
                    self.count(k);
                }
            }
            if band > 0.0 {
                let (k0, k1) = keys(b + band, a + band);
                for k in k0..=k1 {
                    let l = bins.centre(k);
                    if l >= self.reference_n && l - band > b {
                        self.arm(k);
                    }
                }
            }
        }
    }

    fn count(&mut self, k: i64) {
        if self.reset_band_n > 0.0 {
            if self.disarmed.get(k) != 0.0 {
                return;
            }
            self.disarmed.add(k, 1.0);
        }
        self.counts.add(k, 1.0);
    }

    fn arm(&mut self, k: i64) {
        if self.disarmed.get(k) != 0.0 {
            self.disarmed.add(k, -1.0);
        }
    }

    /// The counts so far, the pending run to the last sample included, per level key.
    pub fn counts(&self) -> Dense {
        let mut s = self.clone();
        if s.dir != 0.0 {
            s.run(s.last, s.ext);
        }
        if s.reset_band_n > 0.0 {
            return s.counts;
        }
        let mut out = Dense::default();
        let mut sum = 0.0;
        for (i, d) in s.counts.values.iter().enumerate() {
            sum += d;
            if sum != 0.0 {
                out.add(s.counts.offset + i as i64, sum);
            }
        }
        out
    }

    /// The reference, N.
    pub fn reference_n(&self) -> f64 {
        self.reference_n
    }
}

/// The first level key (clamped to the grid's levels, one past the last if none) whose centre
/// is `≥ x` (`strict`: `> x`); the levels' centres increase with the key.
#[inline]
fn first_level(bins: &SpectrumBins, x: f64, strict: bool) -> i64 {
    let (kmin, kmax) = bins.level_keys();
    let above = |k: i64| {
        let c = bins.centre(k);
        if strict {
            c > x
        } else {
            c >= x
        }
    };
    // `x`'s bin up to the rounding of `key` (off by one at most, at a bin edge, half a bin
    // from any level): the first level is at most one key below it or two above. Bounded
    // steps (not a search loop the compiler would vectorise over the whole grid): at most two
    // down while the level below is above `x`, then at most three up while the level is not,
    // each step taken only if the one before it was (after a step down the level is above
    // `x`: no step up). Summed without branches: which way a run's end moves is data.
    let k = bins.key(x).max(kmin).min(kmax + 1);
    let d1 = (k > kmin) & above(k - 1);
    let d2 = d1 & (k - 1 > kmin) & above(k - 2);
    let u1 = !d1 & (k <= kmax) & !above(k);
    let u2 = u1 & (k < kmax) & !above(k + 1);
    let u3 = u2 & (k + 1 < kmax) & !above(k + 2);
    k - i64::from(d1) - i64::from(d2) + i64::from(u1) + i64::from(u2) + i64::from(u3)
}

/// The first level keys whose centre is `≥ x` and `> x` ([`first_level`]; they differ only
/// when `x` is a centre).
fn first_levels(bins: &SpectrumBins, x: f64) -> (i64, i64) {
    let ge = first_level(bins, x, false);
    let (_, kmax) = bins.level_keys();
    if ge <= kmax && bins.centre(ge) == x {
        (ge, ge + 1)
    } else {
        (ge, ge)
    }
}

/// The grid's level keys for [`LevelGrid::first_levels`], looked up once per counter instead
/// of per run end: the levels `kmin..=kmax` and the clamp `kmin..=k_hi` of `x`'s key there
/// (`k_hi = min(top, kmax + 1)`: [`first_level`]'s `key(x).max(kmin).min(kmax + 1)`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct LevelGrid {
    bins: SpectrumBins,
    kmin: i64,
    kmax: i64,
    k_hi: i64,
}

impl LevelGrid {
    fn new(bins: SpectrumBins) -> Self {
        let (kmin, kmax) = bins.level_keys();
        LevelGrid {
            bins,
            kmin,
            kmax,
            k_hi: bins.top().min(kmax + 1),
        }
    }

    /// [`first_levels`] of `x`, from two centres: `x`'s clamped key `k` (as in
    /// [`first_level`]) gives `ge = k` if the level `L_k ≥ x` (or `k` is past the last level),
    /// else `k + 1`; that is the answer when the level on its other side confirms it (`ge` is
    /// the first level: `L_{ge−1} < x` or `ge = kmin`, `L_{ge} ≥ x` or `ge > kmax`; the
    /// centres are non-decreasing in the key, so the answer is unique). `k` is off by one at
    /// most, at a bin edge, half a bin from any level, so the check nearly always holds;
    /// otherwise [`first_levels`]' bounded steps decide, as before.
    #[inline(always)]
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(c >= x)`: [`first_level`]'s `!above(k)`
    fn first_levels(&self, x: f64) -> (i64, i64) {
        let b = &self.bins;
        let k = (((x - b.lo) * b.inv_width) as i64)
            .max(self.kmin)
            .min(self.k_hi);
        let c = b.centre(k);
        let up = k <= self.kmax && !(c >= x);
        let ge = k + i64::from(up);
        // The level on `ge`'s other side: `L_{k+1}` after a step up, `L_{k−1}` without.
        let other = b.centre(if up { k + 1 } else { k - 1 });
        let confirmed = if up {
            ge > self.kmax || other >= x
        } else {
            k == self.kmin || !(other >= x)
        };
        if !confirmed {
            return first_levels_cold(b, x);
        }
        let c_ge = if up { other } else { c };
        (ge, ge + i64::from(ge <= self.kmax && c_ge == x))
    }
}

/// [`first_levels`] out of line, for [`LevelGrid::first_levels`]' unconfirmed case.
#[cold]
#[inline(never)]
fn first_levels_cold(bins: &SpectrumBins, x: f64) -> (i64, i64) {
    first_levels(bins, x)
}

/// Counts per integer key in `u32` cells, grown on demand: the sweep's time-at-level tally
/// (one integer add per sample or, in its run-length pass, per run of samples in one bin),
/// turned into a [`Dense`] when results are read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tally {
    offset: i64,
    counts: Vec<u32>,
}

impl Tally {
    /// One count at `key`.
    #[inline(always)]
    pub fn add(&mut self, key: i64) {
        self.add_n(key, 1);
    }

    /// `n` counts at `key`.
    #[inline(always)]
    pub fn add_n(&mut self, key: i64, n: u32) {
        let i = key.wrapping_sub(self.offset) as usize;
        match self.counts.get_mut(i) {
            Some(c) => *c += n,
            None => self.grow_add(key, n),
        }
    }

    #[cold]
    #[inline(never)]
    fn grow_add(&mut self, key: i64, n: u32) {
        if self.counts.is_empty() {
            self.offset = key;
            self.counts.push(0);
        } else if key < self.offset {
            let n = (self.offset - key) as usize;
            self.counts.splice(0..0, std::iter::repeat_n(0, n));
            self.offset = key;
        } else {
            self.counts.resize((key - self.offset) as usize + 1, 0);
        }
        self.counts[(key - self.offset) as usize] += n;
    }

    /// Empties it (keeps the memory).
    pub fn clear(&mut self) {
        self.counts.iter_mut().for_each(|c| *c = 0);
    }

    /// The counts as a [`Dense`] (non-zero cells).
    pub fn to_dense(&self) -> Dense {
        let mut d = Dense::default();
        for (i, &c) in self.counts.iter().enumerate().filter(|(_, c)| **c != 0) {
            d.add(self.offset + i as i64, c as f64);
        }
        d
    }
}

/// Samples per force bin ([`SpectrumBins::key`]; a fixed grid's guard keys count the samples
/// out of range).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TimeAtLevel {
    pub samples: Dense,
}

impl TimeAtLevel {
    /// One sample at force `x`.
    #[inline(always)]
    pub fn add(&mut self, bins: &SpectrumBins, x: f64) {
        self.samples.add(bins.key(x), 1.0);
    }

    /// Samples outside a fixed grid.
    pub fn out_of_range(&self, bins: &SpectrumBins) -> f64 {
        match bins.fixed {
            Some(b) => self.samples.get(0) + self.samples.get(b as i64 + 1),
            None => 0.0,
        }
    }
}

/// The per-sample spectra of a segment: level crossings and time-at-level.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelSpectra {
    pub level_crossings: Dense,
    pub reference_n: f64,
    pub time_at_level: TimeAtLevel,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// A reproducible pseudo-random sequence in [0, 1).
    fn lcg(seed: u64, n: usize) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect()
    }

    /// Brute force, per sample: ASTM §5.1.1 (and §5.1.2 with `band > 0`) at every level.
    fn brute(bins: &SpectrumBins, x: &[f64], r: f64, band: f64) -> BTreeMap<i64, f64> {
        let (kmin, kmax) = bins.level_keys();
        let lo = x.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let k0 = (bins.key(lo) - 2).max(kmin);
        let k1 = (bins.key(hi) + 2).min(kmax);
        let mut out = BTreeMap::new();
        for k in k0..=k1 {
            let l = bins.centre(k);
            let mut armed = true;
            let mut n = 0.0;
            for w in x.windows(2) {
                let (p, c) = (w[0], w[1]);
                if l >= r {
                    if p <= l && l < c && armed {
                        n += 1.0;
                        armed = band <= 0.0;
                    }
                    if band > 0.0 && c < l - band {
                        armed = true;
                    }
                } else {
                    if c < l && l <= p && armed {
                        n += 1.0;
                        armed = band <= 0.0;
                    }
                    if band > 0.0 && c > l + band {
                        armed = true;
                    }
                }
            }
            if n > 0.0 {
                out.insert(k, n);
            }
        }
        out
    }

    fn streamed(bins: SpectrumBins, x: &[f64], r: f64, band: f64) -> BTreeMap<i64, f64> {
        let mut lc = LevelCrossings::new(bins, r, band);
        for &v in x {
            lc.push(v);
        }
        lc.counts().iter().collect()
    }

    #[test]
    fn level_crossings_match_a_brute_force_count() {
        for (seed, band) in [(1, 0.0), (2, 0.0), (3, 0.15), (4, 0.4), (5, 1.3)] {
            // A random walk with plateaus (repeated samples) and a random signal.
            let u = lcg(seed, 4000);
            let mut walk = vec![0.0];
            for (i, v) in u.iter().enumerate() {
                let last = *walk.last().unwrap();
                walk.push(if i % 17 == 0 {
                    last
                } else {
                    last + (v - 0.5) * 0.7
                });
            }
            let noise: Vec<f64> = u.iter().map(|v| (v - 0.5) * 6.0).collect();
            for x in [&walk, &noise] {
                for bins in [SpectrumBins::open(0.25), SpectrumBins::fixed(-2.0, 2.0, 9)] {
                    for r in [0.0, 0.6, -1.1] {
                        assert_eq!(
                            streamed(bins, x, r, band),
                            brute(&bins, x, r, band),
                            "seed {seed} band {band} reference {r} bins {bins:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn level_crossings_of_a_hand_built_signal() {
        // Levels at 0.5, 1.5, 2.5, … (width 1); reference 0.
        let bins = SpectrumBins::open(1.0);
        let x = [0.0, 3.0, 1.0, 2.0, 0.2, 3.0, -2.0];
        let c = streamed(bins, &x, 0.0, 0.0);
        let at = |l: f64| c.get(&bins.key(l)).copied().unwrap_or(0.0);
        // Up: 0→3 crosses 0.5, 1.5, 2.5; 1→2 crosses 1.5; 0.2→3 crosses 0.5, 1.5, 2.5.
        assert_eq!((at(0.5), at(1.5), at(2.5)), (2.0, 3.0, 2.0));
        // Down (levels below 0): 3 → −2 crosses −0.5, −1.5.
        assert_eq!((at(-0.5), at(-1.5)), (1.0, 1.0));
        // A reset band of 0.6: 1.5 is armed again only below 0.9, which 2→0.2 reaches, 1.0
        // does not: 0→3 counts 1.5, 1→2 does not, 0.2→3 does.
        // (0.5 is armed again only below −0.1, 2.5 below 1.9, which 3→1 reaches.)
        let c = streamed(bins, &x, 0.0, 0.6);
        let at = |l: f64| c.get(&bins.key(l)).copied().unwrap_or(0.0);
        assert_eq!((at(0.5), at(1.5), at(2.5)), (1.0, 2.0, 2.0));
    }

    #[test]
    fn the_grid_s_first_levels_match_the_bounded_steps() {
        // Random forces, the levels' exact centres and their neighbours one ulp either side,
        // the bin edges, and forces beyond a fixed grid and far out of an open one.
        let u = lcg(31, 20_000);
        for bins in [
            SpectrumBins::open(0.25),
            SpectrumBins::open(37.0),
            SpectrumBins::fixed(-2.0, 2.0, 9),
            SpectrumBins::fixed(3100.0, 3500.0, 7),
        ] {
            let grid = LevelGrid::new(bins);
            let (kmin, kmax) = bins.level_keys();
            let w = bins.width_n();
            let mut xs: Vec<f64> = u.iter().map(|v| (v - 0.5) * 400.0 * w).collect();
            let k0 = bins.key(0.0);
            for k in (k0 - 20).max(kmin)..=(k0 + 20).min(kmax) {
                // An exact centre: its own key (≥) and the next (>).
                let c = bins.centre(k);
                assert_eq!(grid.first_levels(c), (k, k + 1), "centre {k} bins {bins:?}");
                let edge = c - w / 2.0;
                xs.extend([
                    c.next_up(),
                    c.next_down(),
                    edge,
                    edge.next_up(),
                    edge.next_down(),
                ]);
            }
            xs.extend([1e300, -1e300, bins.centre(0), bins.centre(bins.top())]);
            xs.extend([
                bins.centre(kmin - 1),
                bins.centre(kmax + 1),
                bins.centre(kmax),
            ]);
            for &x in &xs {
                assert_eq!(
                    grid.first_levels(x),
                    first_levels(&bins, x),
                    "x {x} bins {bins:?}"
                );
            }
        }
    }

    #[test]
    fn time_at_level_matches_a_brute_force_count() {
        let x: Vec<f64> = lcg(9, 5000).iter().map(|v| (v - 0.5) * 10.0).collect();
        for bins in [SpectrumBins::open(0.3), SpectrumBins::fixed(-4.0, 4.5, 17)] {
            let mut t = TimeAtLevel::default();
            x.iter().for_each(|&v| t.add(&bins, v));
            let w = bins.width_n();
            match bins.fixed_range() {
                None => {
                    for (k, n) in t.samples.iter() {
                        let lo = bins.centre(k) - w / 2.0;
                        let want = x.iter().filter(|&&v| v >= lo && v < lo + w).count();
                        assert_eq!(n, want as f64, "bin {k}");
                    }
                }
                Some((min, max, b)) => {
                    for i in 0..b {
                        let lo = min + i as f64 * w;
                        let want = x.iter().filter(|&&v| v >= lo && v < lo + w).count();
                        assert_eq!(t.samples.get(i as i64 + 1), want as f64, "bin {i}");
                    }
                    let out = x.iter().filter(|&&v| v < min || v >= max).count();
                    assert_eq!(t.out_of_range(&bins), out as f64);
                }
            }
            assert_eq!(t.samples.total(), x.len() as f64);
        }
    }

    #[test]
    fn the_matrix_holds_its_cells_dense_and_beyond_its_cap_in_a_map() {
        // Keys in a small span (dense all along), then spreading past `DENSE_CELLS` (the
        // map): every cell as a `BTreeMap` summed in the same order, read in key order.
        let u = lcg(17, 6000);
        let mut m = Matrix::default();
        let mut map = Matrix {
            sparse: Some(HashMap::default()),
            ..Matrix::default()
        };
        let mut want: BTreeMap<(i64, i64), (f64, f64)> = BTreeMap::new();
        for (i, w) in u.chunks_exact(3).enumerate() {
            let span = if i < 1000 { 9.0 } else { 200.0 };
            let key = (
                (w[0] * span) as i64 - (span / 3.0) as i64,
                (w[1] * span) as i64 + 7,
            );
            let c = m.cell(key);
            c.count += 0.5;
            c.damage += w[2];
            let e = want.entry(key).or_default();
            e.0 += 0.5;
            e.1 += w[2];
            if i < 1000 {
                let c = map.cell(key);
                c.count += 0.5;
                c.damage += w[2];
            }
            if i == 999 {
                // Dense, and equal to the same cells in a map.
                assert!(m.sparse.is_none() && m.cells.len() <= Matrix::DENSE_CELLS);
                assert_eq!(m, map);
                assert_eq!(m.len(), map.len());
                assert_eq!(m[&key], map[&key]);
            }
        }
        assert!(m.sparse.is_some());
        let got: Vec<_> = m.iter().map(|(k, c)| (k, (c.count, c.damage))).collect();
        assert_eq!(got, want.into_iter().collect::<Vec<_>>());
        assert_ne!(m, map);
    }

    #[test]
    fn the_damage_equivalent_load_has_its_closed_form() {
        // 10 cycles of 200 N and 1000 of 100 N, m = 4, N_eq = 1e6:
        // ΔF_eq = ((10·200⁴ + 1000·100⁴) / 1e6)^(1/4).
        let p = SpectraParams {
            bins: SpectrumBins::open(50.0),
            reset_band_n: 0.0,
            del_slope: 4.0,
            del_cycles: 1e6,
        };
        let mut s = CycleSpectra::new(&p);
        let cycle = |from: f64, to: f64, count| Cycle {
            range: (from - to).abs(),
            mean: (from + to) / 2.0,
            count,
            from,
            to,
        };
        for _ in 0..10 {
            s.add(&cycle(-100.0, 100.0, 1.0), 0.0);
        }
        for _ in 0..2000 {
            s.add(&cycle(0.0, 100.0, 0.5), 0.0);
        }
        let want = ((10.0 * 200f64.powi(4) + 1000.0 * 100f64.powi(4)) / 1e6).powf(0.25);
        let got = damage_equivalent_load(s.del_sum, 4.0, 1e6);
        assert!((got - want).abs() <= 1e-12 * want, "{got} {want}");
        assert_eq!(
            s.from_to[&(p.bins.key(-100.0), p.bins.key(100.0))].count,
            10.0
        );
        assert_eq!(
            s.range_mean[&(p.bins.range_key(100.0), p.bins.key(50.0))].count,
            1000.0
        );
    }

    #[test]
    fn the_matrix_holds_the_chain_s_damage_and_the_sweep_counts_as_the_scalar_models() {
        // With a reset band (the counters' per-level path) and without (the difference
        // array the sweep's turning points feed).
        for band in [50.0, 0.0] {
            for portable in [false, true] {
                sweep_counts_as_the_scalar_models(band, SpectrumBins::open(100.0), portable);
            }
        }
        // A fixed grid narrower than the forces (its guard bins: the time-at-level's clamp in
        // the sweep's run-length pass) and one of fine bins (a bin change nearly every sample).
        for bins in [
            SpectrumBins::fixed(3100.0, 3500.0, 7),
            SpectrumBins::fixed(2000.0, 5000.0, 3000),
        ] {
            for portable in [false, true] {
                sweep_counts_as_the_scalar_models(0.0, bins, portable);
            }
        }
    }

    fn sweep_counts_as_the_scalar_models(band: f64, bins: SpectrumBins, portable: bool) {
        use crate::fatigue::{FatigueParams, SpringFatigue};
        use crate::iso2631::Weighting;
        use crate::quarter_car::{QuarterCar, QuarterCarParams};
        use crate::rainflow::ResidueMode;
        use crate::sweep::Sweep;
        let fs = 1000.0;
        // A rough road's lower-arm acceleration: a random walk of steps, m/s².
        let u = lcg(21, 30_000);
        let mut a = Vec::with_capacity(u.len());
        let mut x = 0.0;
        for v in &u {
            x = 0.97 * x + (v - 0.5) * 12.0;
            a.push(x);
        }
        let p = SpectraParams {
            bins,
            reset_band_n: band,
            del_slope: 12.5,
            del_cycles: 1e6,
        };
        let fp = FatigueParams::default();
        // Five variants: two lane groups, the second with padding lanes.
        let cars: Vec<QuarterCarParams> = [14.0, 18.0, 22.0, 26.0, 30.0]
            .iter()
            .map(|&k| QuarterCarParams {
                stiffness_n_per_mm: k,
                ..QuarterCarParams::default()
            })
            .collect();
        let mut sweep = Sweep::new(&cars, &fp, Weighting::Wk, fs).unwrap();
        if portable {
            sweep = sweep.portable();
        }
        let mut sweep = sweep.with_spectra(&p, None, 0.5);
        // A first segment, then the one checked (the spectra start again with it).
        sweep.start_segment();
        for &v in a.iter().rev().take(777) {
            sweep.push(v, true);
        }
        sweep.start_segment();
        for &v in &a {
            sweep.push(v, true);
        }
        let seg = sweep.segment(ResidueMode::Half);
        // The input's time-at-level: bin ⌊a/w⌋, counted here directly.
        let mut accel = BTreeMap::new();
        for &v in &a {
            *accel.entry((v / 0.5).floor() as i64).or_insert(0.0) += 1.0;
        }
        let got: BTreeMap<i64, f64> = sweep.accel_time_at_level().unwrap().iter().collect();
        assert_eq!(got, accel);
        let drive = sweep.drive(ResidueMode::Half);
        for (i, c) in cars.iter().enumerate() {
            let mut car = QuarterCar::new(c, fs).unwrap();
            let mut fat = SpringFatigue::new(&fp).unwrap().with_spectra(&p);
            let reference = c.sprung_mass_kg * crate::quarter_car::STANDARD_GRAVITY_MPS2;
            let mut lc = LevelCrossings::new(p.bins, reference, p.reset_band_n);
            let mut t = TimeAtLevel::default();
            for &v in &a {
                let f = car.push(v).spring_force_n;
                fat.push(f);
                lc.push(f);
                t.add(&p.bins, f);
            }
            let want = fat.finish(ResidueMode::Half);
            let got = &seg[i];
            assert_eq!(got.fatigue.damage, want.damage, "variant {i}");
            assert_eq!(got.fatigue.spectra, want.spectra, "variant {i}");
            // The drive chain saw the first segment's samples too.
            let mut car = QuarterCar::new(c, fs).unwrap();
            let mut whole = SpringFatigue::new(&fp).unwrap().with_spectra(&p);
            for &v in a.iter().rev().take(777).chain(&a) {
                whole.push(car.push(v).spring_force_n);
            }
            assert_eq!(
                drive[i].spectra,
                whole.finish(ResidueMode::Half).spectra,
                "variant {i}"
            );
            let levels = got.levels.as_ref().unwrap();
            assert_eq!(levels.level_crossings, lc.counts(), "variant {i}");
            assert_eq!(levels.time_at_level, t, "variant {i}");
            assert_eq!(levels.reference_n, reference);
            // The matrix's cells hold the chain's damage (1e-9 relative) and its cycles.
            let sp = want.spectra.as_ref().unwrap();
            let cell_damage: f64 = sp.from_to.values().map(|c| c.damage).sum();
            let rm_damage: f64 = sp.range_mean.values().map(|c| c.damage).sum();
            let cell_cycles: f64 = sp.from_to.values().map(|c| c.count).sum();
            assert!(want.damage > 0.0);
            assert_eq!(t.samples.total(), a.len() as f64);
            if bins.fixed_range().is_some() {
                // The narrow grid's guard bins are reached; cycles out of a fixed grid are
                // not in the matrices.
                assert!(bins.width_n() < 10.0 || t.out_of_range(&bins) > 0.0);
                continue;
            }
            assert!((cell_damage - want.damage).abs() <= 1e-9 * want.damage);
            assert!((rm_damage - want.damage).abs() <= 1e-9 * want.damage);
            assert_eq!(cell_cycles, want.cycles);
            assert_eq!(sp.out_of_range, 0.0);
        }
        // Spectra on or off: the same damage, bit for bit.
        let mut plain = Sweep::new(&cars, &fp, Weighting::Wk, fs).unwrap();
        if portable {
            plain = plain.portable();
        }
        plain.start_segment();
        for &v in &a {
            plain.push(v, true);
        }
        let off = plain.segment(ResidueMode::Half);
        for (on, off) in seg.iter().zip(&off) {
            assert_eq!(on.fatigue.damage, off.fatigue.damage);
            assert_eq!(on.ride, off.ride);
            assert!(off.levels.is_none() && off.fatigue.spectra.is_none());
        }
    }
}
