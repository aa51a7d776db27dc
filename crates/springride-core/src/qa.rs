//! Load-data quality checks on the measured (gravity-free, dynamic) acceleration, streamed
//! sample by sample before any damage is computed: [`QaDetector`] (spikes, flat lines,
//! clipping, offset, drift, noise floor; bounded memory, O(1) amortised per sample) and, for
//! `mode = "exclude"`, [`QaCleaner`], a bounded delay line that replaces flagged samples by
//! linear interpolation between their nearest good neighbours.
//!
//! * **Spikes** (a Hampel-type identifier on the first differences, Hampel 1974, JASA 69:383;
//!   Pearson 2002, IEEE Trans. Control Syst. Technol. 10:55): sample `i` is a spike when it
//!   jumps away from *both* neighbours, `|x_i − x_{i−1}| > k·s` and `|x_{i+1} − x_i| > k·s`
//!   with opposite signs, and the jump into it is [`SPIKE_CONTRAST`] times the jump before it,
//!   `|x_i − x_{i−1}| > 3·|x_{i−1} − x_{i−2}|` (so a signal that gets loud after a quiet
//!   block, a car driving off, is not a storm of spikes). The robust local scale `s = max(1.4826·MAD(d), spike_min_scale)` is
//!   the median absolute deviation of the first differences `d` of the previous block of
//!   `spike_block_samples` differences, taken about zero (`median |d|`: the differences'
//!   median is ≈ 0; 1.4826 = 1/Φ⁻¹(¾) makes it a standard deviation for Gaussian data); it is
//!   computed once per block by a histogram select around the last block's median (two
//!   passes over the block and a select over a few values: O(B) per block, O(1) amortised
//!   per sample). The first block of a segment is judged
//!   against its own scale when it completes.
//! * **Flat** (a stuck sensor): at least `flat_min_samples` identical consecutive samples
//!   (not at full scale: that is clipping).
//! * **Clipped**: at least `clip_min_samples` consecutive samples with
//!   `|x| ≥ (1 − CLIP_TOLERANCE)·full_scale`.
//! * **Offset**: the segment mean against the expected zero: the models take the dynamic
//!   acceleration (gravity removed; a wheel's vertical velocity is bounded, so its mean
//!   acceleration over a segment is `Δv/T ≈ 0`); flagged when `|mean| > offset_max_mps2`.
//! * **Drift**: the least-squares slope of `x` against time, from `Σx, Σi·x` and the closed
//!   forms of `Σi, Σi²` (i: the sample's index; per second over the mean sample interval), flagged when `|slope| > drift_max_mps2_per_min` over a
//!   segment of at least `drift_min_s` (a shorter one's slope is the road's, not the sensor's).
//! * **Noise floor**: `min_blocks(1.4826·MAD(d))/√2`, the quietest block's robust difference
//!   scale (unfloored) as a
//!   white-noise σ (white noise of σ has differences of σ√2): flagged below `noise_min_mps2`
//!   (quieter than any accelerometer: a dead, frozen or synthetic channel) or above
//!   `noise_max_mps2`. The r.m.s. of all first differences is reported beside it.

use serde::{Deserialize, Serialize};

/// A spike's jump in is this many times the jump before it (see the module doc).
pub const SPIKE_CONTRAST: f64 = 3.0;

/// At most this many times are kept per check ([`Check::times_s`]).
pub const MAX_TIMES: usize = 100;

/// The MAD's consistency constant for a normal distribution, `1/Φ⁻¹(3/4)`.
pub const MAD_TO_SIGMA: f64 = 1.4826;

/// A sample is at full scale when `|x| ≥ (1 − CLIP_TOLERANCE)·full_scale` (0.1 %: a few LSB
/// of a 12-bit converter, so a clipped value with a little conversion noise still counts).
pub const CLIP_TOLERANCE: f64 = 1e-3;

/// What the evaluator does with the flagged samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QaMode {
    /// Flag only; every result is computed from the samples as they are.
    #[default]
    Report,
    /// Replace spikes and flat / clipped runs by linear interpolation ([`QaCleaner`]) before
    /// the models see them.
    Exclude,
    /// No check runs (nothing computed per sample): the segment's `qa` says only
    /// `{"mode": "off"}` and no segment is `qa_failed`.
    Off,
}

crate::named::named!(QaMode { Report => "report", Exclude => "exclude", Off => "off" });

/// `[analysis.qa]`: the thresholds of the checks (defaults and their sources in each field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QaConfig {
    /// `report` (flag; results as without QA), `exclude` (interpolate flagged samples) or
    /// `off` (no checks).
    pub mode: QaMode,
    /// Spike threshold in robust scales. Default 8: for Gaussian differences a sample beyond
    /// 8 s from both neighbours has a probability below 1e-15 (Hampel's usual 3 is meant for
    /// the values themselves and flags road impacts).
    pub spike_k: f64,
    /// Differences per block of the spike scale (≈ 1 s at 1 kHz). Default 1024.
    pub spike_block_samples: usize,
    /// Floor of the spike scale, m/s² (a block of a constant signal has MAD 0). Default
    /// 0.05 m/s², several times the noise of an ADXL345-class part (290 µg/√Hz over 500 Hz ≈
    /// 0.08 m/s² r.m.s. total, `ND·√(1.6·BW)`, Analog Devices' accelerometer definitions).
    pub spike_min_scale_mps2: f64,
    /// Identical consecutive samples that make a flat line. Default 50 (50 ms at 1 kHz): a
    /// live MEMS channel's noise (≥ 0.006 m/s² r.m.s. even for an ADXL355, 22.5 µg/√Hz)
    /// exceeds a 16-bit LSB at ±16 g (0.0048 m/s²), so 50 equal codes are a stuck sensor.
    pub flat_min_samples: u64,
    /// The sensor's full scale, m/s²; `None` = `analysis.max_abs_accel_mps2`. For the serial
    /// DAQ's int16 samples it is `32767 × int16_scale_mps2_per_lsb` (156.9 m/s² at the
    /// default ±16 g scale).
    pub full_scale_mps2: Option<f64>,
    /// Consecutive samples at full scale that make a clipped run. Default 2 (a flat top: one
    /// sample may just touch the full scale).
    pub clip_min_samples: u64,
    /// Largest plausible |segment mean|, m/s². Default 0.5 m/s² (51 mg): well above a MEMS
    /// part's zero-g offset tolerance (tens of mg) and far below an unremoved gravity (9.81).
    pub offset_max_mps2: f64,
    /// Largest plausible |trend|, m/s² per minute. Default 0.5: a sensor's offset drifts with
    /// temperature by well under a mg per minute; a road's own trend over a segment is zero.
    pub drift_max_mps2_per_min: f64,
    /// Shortest segment the drift is flagged on, s. Default 30 s: the road's own apparent
    /// trend falls as T^−1.5 (on the fixtures ±0.4 m/s²/min over 10 s, ±0.07 over 30 s).
    pub drift_min_s: f64,
    /// Smallest plausible noise floor, m/s². Default 0.005 m/s²: below the total noise of the
    /// quietest MEMS accelerometers (ADXL355: 22.5 µg/√Hz × √(1.6·500 Hz) ≈ 0.0062 m/s²).
    pub noise_min_mps2: f64,
    /// Largest plausible noise floor, m/s² (the quietest block's). Default 5 m/s²: 60× the
    /// total noise of an ADXL345-class part; a lower-arm signal whose quietest second still
    /// changes by that much from sample to sample is electrical noise, not road.
    pub noise_max_mps2: f64,
    /// A segment whose flagged samples (spikes + flat + clipped) exceed this share of its
    /// samples is flagged `qa_failed` and left out of the labels and the design decision.
    /// Default 0.01.
    pub max_flagged_share: f64,
    /// `exclude`: the longest flagged stretch that is interpolated, samples (longer ones are
    /// flagged only); the delay line holds this + 2 samples. Default 64.
    pub max_interp_samples: usize,
}

impl Default for QaConfig {
    fn default() -> Self {
        QaConfig {
            mode: QaMode::Report,
            spike_k: 8.0,
            spike_block_samples: 1024,
            spike_min_scale_mps2: 0.05,
            flat_min_samples: 50,
            full_scale_mps2: None,
            clip_min_samples: 2,
            offset_max_mps2: 0.5,
            drift_max_mps2_per_min: 0.5,
            drift_min_s: 30.0,
            noise_min_mps2: 0.005,
            noise_max_mps2: 5.0,
            max_flagged_share: 0.01,
            max_interp_samples: 64,
        }
    }
}

/// A bad `[analysis.qa]` value: the field's name (without the table) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct QaConfigError {
    pub field: &'static str,
    pub message: String,
}

impl QaConfig {
    /// Check every field once.
    pub fn validate(&self) -> Result<(), QaConfigError> {
        let err = |field: &'static str, message: String| Err(QaConfigError { field, message });
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.spike_k) {
            return err("spike_k", format!("must be > 0, got {}", self.spike_k));
        }
        if !(16..=1 << 20).contains(&self.spike_block_samples) {
            return err(
                "spike_block_samples",
                format!("must be 16–1048576, got {}", self.spike_block_samples),
            );
        }
        if !(self.spike_min_scale_mps2.is_finite() && self.spike_min_scale_mps2 >= 0.0) {
            return err(
                "spike_min_scale_mps2",
                format!("must be ≥ 0 m/s², got {}", self.spike_min_scale_mps2),
            );
        }
        if self.flat_min_samples < 2 {
            return err(
                "flat_min_samples",
                format!("must be ≥ 2, got {}", self.flat_min_samples),
            );
        }
        if let Some(fs) = self.full_scale_mps2.filter(|v| !positive(*v)) {
            return err("full_scale_mps2", format!("must be > 0 m/s², got {fs}"));
        }
        if self.clip_min_samples < 1 {
            return err("clip_min_samples", "must be ≥ 1, got 0".into());
        }
        for (field, v) in [
            ("offset_max_mps2", self.offset_max_mps2),
            ("drift_max_mps2_per_min", self.drift_max_mps2_per_min),
            ("drift_min_s", self.drift_min_s),
            ("noise_max_mps2", self.noise_max_mps2),
        ] {
            if !positive(v) {
                return err(field, format!("must be > 0, got {v}"));
            }
        }
        if !(self.noise_min_mps2.is_finite()
            && self.noise_min_mps2 >= 0.0
            && self.noise_min_mps2 < self.noise_max_mps2)
        {
            return err(
                "noise_min_mps2",
                format!(
                    "must be ≥ 0 and below noise_max_mps2 ({}), got {}",
                    self.noise_max_mps2, self.noise_min_mps2
                ),
            );
        }
        if !(0.0..=1.0).contains(&self.max_flagged_share) {
            return err(
                "max_flagged_share",
                format!("must be in [0, 1], got {}", self.max_flagged_share),
            );
        }
        if self.max_interp_samples > 100_000 {
            return err(
                "max_interp_samples",
                format!("must be ≤ 100000, got {}", self.max_interp_samples),
            );
        }
        Ok(())
    }
}

/// One check's result: how often it fired and when.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Check {
    /// Flagged samples (spikes), runs (flat, clipped) or 0/1 (the segment-wide checks).
    pub count: u64,
    /// Time of each flagged sample or run start (the segment start for a segment-wide check),
    /// seconds from the input's start; the first [`MAX_TIMES`].
    pub times_s: Vec<f64>,
}

impl Check {
    /// Count one more, at `t_s` (kept while fewer than [`MAX_TIMES`] are).
    pub fn add(&mut self, t_s: f64) {
        self.count += 1;
        if self.times_s.len() < MAX_TIMES {
            self.times_s.push(t_s);
        }
    }
}

/// Spikes: the check and the range of the robust scales used.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct SpikeCheck {
    #[serde(flatten)]
    pub check: Check,
    /// The threshold factor `k`.
    pub k: f64,
    /// Smallest and largest robust scale `s` of the segment's blocks, m/s² (null before a
    /// block completed).
    pub scale_min_mps2: Option<f64>,
    pub scale_max_mps2: Option<f64>,
}

/// Flat or clipped runs: the check and the samples in them.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct RunCheck {
    #[serde(flatten)]
    pub check: Check,
    /// Samples in the flagged runs.
    pub samples: u64,
}

/// Clipping: the runs and the level counted as full scale.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct ClipCheck {
    #[serde(flatten)]
    pub runs: RunCheck,
    /// `(1 − CLIP_TOLERANCE)·full_scale`, m/s².
    pub level_mps2: f64,
}

/// A segment-wide check with its measured value.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct OffsetCheck {
    #[serde(flatten)]
    pub check: Check,
    /// Segment mean, m/s² (null without samples).
    pub mean_mps2: f64,
}

/// The segment's linear trend.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct DriftCheck {
    #[serde(flatten)]
    pub check: Check,
    /// Least-squares slope, m/s² per minute (null with fewer than 2 samples).
    pub slope_mps2_per_min: f64,
}

/// The noise floor.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct NoiseCheck {
    #[serde(flatten)]
    pub check: Check,
    /// The noise floor, `min_blocks(1.4826·MAD(d))/√2`, m/s² (null before a block completed: not checked).
    pub rms_mps2: Option<f64>,
    /// R.m.s. of all first differences, m/s².
    pub diff_rms_mps2: f64,
}

/// The checks of one segment (the segment JSON's `qa`, with the evaluator's `dropouts`).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct QaChecks {
    pub spikes: SpikeCheck,
    pub flat: RunCheck,
    pub clipped: ClipCheck,
    pub offset: OffsetCheck,
    pub drift: DriftCheck,
    pub noise: NoiseCheck,
}

impl QaChecks {
    /// Flagged samples: spikes + flat-run + clipped-run samples.
    pub fn flagged_samples(&self) -> u64 {
        self.spikes.check.count + self.flat.samples + self.clipped.runs.samples
    }
}

/// Samples newly flagged by one [`QaDetector::push`], by index from the segment's first
/// sample (0): what [`QaCleaner`] needs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Flagged {
    /// The previous sample is a spike.
    pub spike: Option<u64>,
    /// Samples `from..=to` are in a flat or clipped run.
    pub run: Option<(u64, u64)>,
}

/// A run of consecutive samples (flat or clipped) being followed.
#[derive(Debug, Clone, Copy, Default)]
struct Run {
    len: u64,
    start: u64,
    start_t: f64,
}

/// The streaming detector of one segment (see the module doc). Memory: one block of
/// `spike_block_samples` differences (two during the first block).
#[derive(Debug, Clone)]
pub struct QaDetector {
    k: f64,
    min_scale: f64,
    flat_min: u64,
    clip_level: f64,
    clip_min: u64,
    /// Samples pushed.
    n: u64,
    prev: f64,
    prev_t: f64,
    /// The difference ending at the previous sample, and |the one before it|.
    d_prev: f64,
    ad_prev2: f64,
    /// `k·s` of the current block (∞ before the first block completed).
    threshold: f64,
    /// The smallest unfloored block scale (the noise floor's).
    raw_scale_min: Option<f64>,
    /// |d| of the current block as bits (non-negative floats order as their bit patterns,
    /// so the median is an integer select), `fill` of them so far.
    block: Box<[u64]>,
    fill: usize,
    /// The last block's median (bits) and a block-sized buffer, for [`robust_scale_bits`].
    median_guess: Option<u64>,
    scratch: Vec<u64>,
    /// The first block's signed differences and sample times (for judging it once it
    /// completes); emptied then.
    first_d: Vec<f64>,
    first_t: Vec<f64>,
    flat: Run,
    clip: Run,
    t0: f64,
    /// Σx and Σ i·x (i: the sample's index; Σi, Σi² in closed form).
    sum_x: f64,
    sum_ix: f64,
    sum_dd: f64,
    checks: QaChecks,
    offset_max: f64,
    drift_max: f64,
    drift_min_s: f64,
    noise_min: f64,
    noise_max: f64,
}

impl QaDetector {
    /// A detector with `cfg`'s thresholds; `full_scale_mps2` is used where
    /// `cfg.full_scale_mps2` is `None`.
    pub fn new(cfg: &QaConfig, full_scale_mps2: f64) -> Self {
        let full_scale = cfg.full_scale_mps2.unwrap_or(full_scale_mps2);
        let clip_level = (1.0 - CLIP_TOLERANCE) * full_scale;
        let b = cfg.spike_block_samples;
        QaDetector {
            k: cfg.spike_k,
            min_scale: cfg.spike_min_scale_mps2,
            flat_min: cfg.flat_min_samples,
            clip_level,
            clip_min: cfg.clip_min_samples,
            n: 0,
            prev: 0.0,
            prev_t: 0.0,
            d_prev: 0.0,
            ad_prev2: 0.0,
            threshold: f64::INFINITY,
            raw_scale_min: None,
            block: vec![0; b].into_boxed_slice(),
            fill: 0,
            median_guess: None,
            scratch: Vec::new(),
            first_d: Vec::with_capacity(b),
            first_t: Vec::with_capacity(b + 1),
            flat: Run::default(),
            clip: Run::default(),
            t0: 0.0,
            sum_x: 0.0,
            sum_ix: 0.0,
            sum_dd: 0.0,
            checks: QaChecks {
                spikes: SpikeCheck {
                    k: cfg.spike_k,
                    ..SpikeCheck::default()
                },
                clipped: ClipCheck {
                    level_mps2: clip_level,
                    ..ClipCheck::default()
                },
                ..QaChecks::default()
            },
            offset_max: cfg.offset_max_mps2,
            drift_max: cfg.drift_max_mps2_per_min,
            drift_min_s: cfg.drift_min_s,
            noise_min: cfg.noise_min_mps2,
            noise_max: cfg.noise_max_mps2,
        }
    }

    /// The index of the earliest sample whose flags may still change (the newest sample, or
    /// the start of a flat or clipped run not yet long enough): [`QaCleaner`] keeps it.
    #[inline]
    pub fn pending_from(&self) -> u64 {
        let newest = self.n.saturating_sub(1);
        let mut p = newest;
        if self.flat.len >= 2 && self.flat.len < self.flat_min {
            p = p.min(self.flat.start);
        }
        if self.clip.len >= 1 && self.clip.len < self.clip_min {
            p = p.min(self.clip.start);
        }
        p
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> u64 {
        self.n
    }

    /// One sample `x` (m/s², finite) at `t_s` (seconds from the input's start). The common
    /// case (nothing flagged) is a few compares and four multiply-adds.
    #[inline(always)]
    pub fn push(&mut self, x: f64, t_s: f64) -> Flagged {
        let i = self.n;
        self.n += 1;
        self.sum_x += x;
        self.sum_ix += i as f64 * x;
        let mut out = Flagged::default();
        let clipped = x.abs() >= self.clip_level;
        if clipped {
            out.run = self.clip_step(i, t_s);
        } else {
            self.clip.len = 0;
        }
        if i == 0 {
            self.t0 = t_s;
            self.first_t.push(t_s);
        } else {
            let d = x - self.prev;
            let ad = d.abs();
            self.sum_dd += d * d;
            let ad_prev = self.d_prev.abs();
            let thr = self.threshold;
            // The previous sample jumped away from both neighbours.
            if ad > thr && ad_prev > thr {
                out.spike = self.spike_at(i - 1, d);
            }
            self.ad_prev2 = ad_prev;
            self.d_prev = d;
            self.block[self.fill] = ad.to_bits();
            self.fill += 1;
            if !self.first_t.is_empty() {
                self.first_d.push(d);
                self.first_t.push(t_s);
            }
            if self.fill == self.block.len() {
                self.end_block();
            }
            if x == self.prev && !clipped {
                if let Some(r) = self.flat_step(i) {
                    out.run = Some(r);
                }
            } else {
                self.flat.len = 0;
            }
        }
        self.prev = x;
        self.prev_t = t_s;
        out
    }

    /// [`QaDetector::push`] of each sample of `x` (at the times `t_s`, as long), the flags
    /// not returned (`--qa report`: nothing consumes them). After the first block, a stretch of
    /// samples that are not clipped, not equal to the one before and not beyond the threshold
    /// with the difference before them (nothing to flag, no run to follow) is taken in one
    /// loop with the sums and the block's differences in registers, in the same order as
    /// `push` (the same sums, bit for bit); every other sample goes through `push`.
    pub fn push_run(&mut self, x: &[f64], t_s: &[f64]) {
        assert_eq!(x.len(), t_s.len());
        let mut k = 0;
        while k < x.len() {
            if self.n > 0 && self.first_t.is_empty() {
                let room = (self.block.len() - self.fill).min(x.len() - k);
                let taken = self.push_plain(&x[k..k + room]);
                if taken > 0 {
                    self.prev_t = t_s[k + taken - 1];
                    k += taken;
                    if self.fill == self.block.len() {
                        self.end_block();
                    }
                    continue;
                }
            }
            let _ = self.push(x[k], t_s[k]);
            k += 1;
        }
    }

    /// The leading samples of `x` (all within the current block, after the first one) that
    /// [`QaDetector::push`] would only add to the sums and the block: taken, and counted
    /// (the caller sets `prev_t` and ends a full block).
    ///
    /// Four samples at a time: their checks (the branches of `push`: clipped, a spike to
    /// judge, a flat run) at once, lane by lane, then, when none fires, their sums in sample
    /// order (the same additions as `push`, bit for bit). The four with a check that fires,
    /// and the last fewer than four, one by one up to the first that fires.
    #[inline]
    fn push_plain(&mut self, x: &[f64]) -> usize {
        let (clip_level, thr) = (self.clip_level, self.threshold);
        let (mut sum_x, mut sum_ix, mut sum_dd) = (self.sum_x, self.sum_ix, self.sum_dd);
        let (mut prev, mut d_prev, mut ad_prev2) = (self.prev, self.d_prev, self.ad_prev2);
        // The sample's index `i as f64`, counted in f64 (exact below 2^53 samples).
        let mut i_f = self.n as f64;
        let block = &mut self.block[self.fill..self.fill + x.len()];
        let mut taken = 0;
        for (x4, slots) in x.chunks_exact(4).zip(block.chunks_exact_mut(4)) {
            let x4: [f64; 4] = x4.try_into().expect("four samples");
            let before = [prev, x4[0], x4[1], x4[2]];
            let d: [f64; 4] = std::array::from_fn(|l| x4[l] - before[l]);
            let ad = d.map(f64::abs);
            let ad_before = [d_prev.abs(), ad[0], ad[1], ad[2]];
            let mut fires = false;
            for l in 0..4 {
                fires |= (x4[l].abs() >= clip_level)
                    | ((ad[l] > thr) & (ad_before[l] > thr))
                    | (x4[l] == before[l]);
            }
            if fires {
                break;
            }
            for l in 0..4 {
                sum_x += x4[l];
                sum_ix += i_f * x4[l];
                i_f += 1.0;
                sum_dd += d[l] * d[l];
                slots[l] = ad[l].to_bits();
            }
            (prev, d_prev, ad_prev2) = (x4[3], d[3], ad[2]);
            taken += 4;
        }
        for (&x, slot) in x[taken..].iter().zip(&mut block[taken..]) {
            let d = x - prev;
            let ad = d.abs();
            let ad_prev = d_prev.abs();
            if (x.abs() >= clip_level) | ((ad > thr) & (ad_prev > thr)) | (x == prev) {
                break;
            }
            sum_x += x;
            sum_ix += i_f * x;
            i_f += 1.0;
            sum_dd += d * d;
            ad_prev2 = ad_prev;
            d_prev = d;
            *slot = ad.to_bits();
            prev = x;
            taken += 1;
        }
        if taken > 0 {
            self.n += taken as u64;
            (self.sum_x, self.sum_ix, self.sum_dd) = (sum_x, sum_ix, sum_dd);
            (self.prev, self.d_prev, self.ad_prev2) = (prev, d_prev, ad_prev2);
            self.fill += taken;
            self.clip.len = 0;
            self.flat.len = 0;
        }
        taken
    }

    /// Sample `at` (between `self.d_prev` and `d`, both beyond the threshold) is a spike if
    /// they have opposite signs and the jump in beats the one before it.
    #[cold]
    fn spike_at(&mut self, at: u64, d: f64) -> Option<u64> {
        let spike =
            (self.d_prev > 0.0) != (d > 0.0) && self.d_prev.abs() > SPIKE_CONTRAST * self.ad_prev2;
        spike.then(|| {
            self.checks.spikes.check.add(self.prev_t);
            at
        })
    }

    #[cold]
    fn clip_step(&mut self, i: u64, t_s: f64) -> Option<(u64, u64)> {
        if self.clip.len == 0 {
            self.clip.start = i;
            self.clip.start_t = t_s;
        }
        self.clip.len += 1;
        let c = &mut self.checks.clipped.runs;
        if self.clip.len == self.clip_min {
            c.check.add(self.clip.start_t);
            c.samples += self.clip.len;
            Some((self.clip.start, i))
        } else if self.clip.len > self.clip_min {
            c.samples += 1;
            Some((i, i))
        } else {
            None
        }
    }

    #[cold]
    fn flat_step(&mut self, i: u64) -> Option<(u64, u64)> {
        if self.flat.len == 0 {
            self.flat = Run {
                len: 1,
                start: i - 1,
                start_t: self.prev_t,
            };
        }
        self.flat.len += 1;
        let c = &mut self.checks.flat;
        if self.flat.len == self.flat_min {
            c.check.add(self.flat.start_t);
            c.samples += self.flat.len;
            Some((self.flat.start, i))
        } else if self.flat.len > self.flat_min {
            c.samples += 1;
            Some((i, i))
        } else {
            None
        }
    }

    /// A block of differences is complete: its robust scale becomes the threshold of the
    /// next block (and, for the first block, judges the first block itself).
    #[cold]
    fn end_block(&mut self) {
        let raw = robust_scale_bits(&self.block, &mut self.median_guess, &mut self.scratch);
        self.fill = 0;
        self.raw_scale_min = Some(self.raw_scale_min.map_or(raw, |m| m.min(raw)));
        let s = raw.max(self.min_scale);
        let sp = &mut self.checks.spikes;
        sp.scale_min_mps2 = Some(sp.scale_min_mps2.map_or(s, |m| m.min(s)));
        sp.scale_max_mps2 = Some(sp.scale_max_mps2.map_or(s, |m| m.max(s)));
        self.threshold = self.k * s;
        if !self.first_t.is_empty() {
            // The first block: its samples 1..B−1 (difference j ends at sample j + 1).
            let (thr, d) = (self.threshold, &self.first_d);
            for j in 0..d.len() - 1 {
                let before = if j > 0 { d[j - 1] } else { 0.0 };
                if is_spike(before, d[j], d[j + 1], thr) {
                    self.checks.spikes.check.add(self.first_t[j + 1]);
                }
            }
            self.first_d = Vec::new();
            self.first_t = Vec::new();
        }
    }

    /// The segment's checks (segment-wide ones evaluated now).
    pub fn finish(mut self) -> QaChecks {
        let n = self.n as f64;
        let start = self.t0;
        let mean = if self.n > 0 { self.sum_x / n } else { f64::NAN };
        self.checks.offset.mean_mps2 = mean;
        if mean.abs() > self.offset_max {
            self.checks.offset.check.add(start);
        }
        // Least squares against the sample index, Σi = n(n−1)/2, Σi² = (n−1)n(2n−1)/6;
        // per second over the mean sample interval.
        // `prev_t`: the last sample's time.
        let duration_s = self.prev_t - self.t0;
        let sum_i = n * (n - 1.0) / 2.0;
        let sum_ii = (n - 1.0) * n * (2.0 * n - 1.0) / 6.0;
        let den = n * sum_ii - sum_i * sum_i;
        let slope = if self.n >= 2 && den > 0.0 && duration_s > 0.0 {
            let per_sample = (n * self.sum_ix - sum_i * self.sum_x) / den;
            per_sample * (n - 1.0) / duration_s * 60.0
        } else {
            f64::NAN
        };
        self.checks.drift.slope_mps2_per_min = slope;
        if slope.abs() > self.drift_max && duration_s >= self.drift_min_s {
            self.checks.drift.check.add(start);
        }
        let noise = &mut self.checks.noise;
        noise.diff_rms_mps2 = if self.n >= 2 {
            (self.sum_dd / (n - 1.0)).sqrt()
        } else {
            f64::NAN
        };
        noise.rms_mps2 = self.raw_scale_min.map(|s| s / std::f64::consts::SQRT_2);
        if let Some(r) = noise.rms_mps2 {
            if r < self.noise_min || r > self.noise_max {
                noise.check.add(start);
            }
        }
        self.checks
    }
}

/// Whether the sample between differences `d_in` and `d_out` (the one before: `d_before`) is
/// a spike at threshold `thr` (see the module doc).
#[inline]
pub fn is_spike(d_before: f64, d_in: f64, d_out: f64, thr: f64) -> bool {
    d_in.abs() > thr
        && d_out.abs() > thr
        && (d_in > 0.0) != (d_out > 0.0)
        && d_in.abs() > SPIKE_CONTRAST * d_before.abs()
}

/// The robust scale of a block from its absolute differences, `1.4826 · median(|d|)` (the
/// MAD about zero: the differences' own median is ≈ 0, their mean is `(x_B − x_0)/B`);
/// reorders `abs_d`.
pub fn robust_scale(abs_d: &mut [f64]) -> f64 {
    if abs_d.is_empty() {
        return 0.0;
    }
    MAD_TO_SIGMA * median_in_place(abs_d)
}

/// [`robust_scale_bits`]' histogram: its buckets, and the low bits of a float's pattern one
/// bucket spans (`2^47`: 32 buckets per binade, the top five mantissa bits), so the histogram
/// spans 8 binades (a factor of 256) around its centre, the values beyond in its edge buckets.
const SELECT_BUCKETS: usize = 256;
const SELECT_SHIFT: u32 = 47;

/// [`robust_scale`] of absolute differences stored as their bits (non-negative floats order
/// as their bits), by [`middle_pair`] around `guess`, the last block's median (the block's
/// middle value without one). `guess` becomes this block's median.
fn robust_scale_bits(abs_bits: &[u64], guess: &mut Option<u64>, scratch: &mut Vec<u64>) -> f64 {
    let n = abs_bits.len();
    let mid = n / 2;
    let centre = guess.unwrap_or(abs_bits[mid]);
    let (below, upper) = middle_pair(abs_bits, mid, centre, scratch);
    let upper = f64::from_bits(upper);
    let median = if n % 2 == 1 {
        upper
    } else {
        0.5 * (below.map_or(upper, f64::from_bits) + upper)
    };
    *guess = Some(median.to_bits());
    MAD_TO_SIGMA * median
}

/// The values at ranks `mid − 1` (`None` for `mid = 0`) and `mid` of `v` (`mid < v.len()`),
/// by a histogram select: one pass counts the values per bucket of their bit pattern
/// (monotone in the value: [`SELECT_BUCKETS`] buckets of [`SELECT_SHIFT`] bits, the values
/// below or above the span around `centre` in the edge buckets), the counts' prefix sums give
/// the buckets holding the two ranks, a second pass gathers those buckets' values into
/// `scratch`, and a select over them (a few values, for a `centre` near the median) finds
/// the two. Exact for any `centre` (a far one only makes the gathered buckets larger).
fn middle_pair(v: &[u64], mid: usize, centre: u64, scratch: &mut Vec<u64>) -> (Option<u64>, u64) {
    let half = SELECT_BUCKETS as u64 / 2;
    let base = (centre >> SELECT_SHIFT).saturating_sub(half);
    let top = SELECT_BUCKETS as u64 - 1;
    let bucket = |b: u64| ((b >> SELECT_SHIFT).saturating_sub(base)).min(top) as usize;
    let mut counts = [0u32; SELECT_BUCKETS];
    for &b in v {
        counts[bucket(b)] += 1;
    }
    // The buckets of ranks `mid − 1` and `mid`, and the values below the first.
    let first_rank = mid.saturating_sub(1);
    let (mut k, mut below) = (0, 0);
    while below + counts[k] as usize <= first_rank {
        below += counts[k] as usize;
        k += 1;
    }
    let (k_first, below_first) = (k, below);
    while below + counts[k] as usize <= mid {
        below += counts[k] as usize;
        k += 1;
    }
    // Their bit patterns `lo..=hi` (the edge buckets reach to the ends).
    let lo = if k_first == 0 {
        0
    } else {
        (base + k_first as u64) << SELECT_SHIFT
    };
    let hi = if k as u64 == top {
        u64::MAX
    } else {
        ((base + k as u64 + 1) << SELECT_SHIFT) - 1
    };
    scratch.resize(v.len(), 0);
    let out = &mut scratch[..];
    let mut m = 0;
    for &b in v {
        out[m] = b;
        m += usize::from(b.wrapping_sub(lo) <= hi - lo);
    }
    let gathered = &mut out[..m];
    let (lower, upper, _) = gathered.select_nth_unstable(mid - below_first);
    // Rank `mid − 1` is in the gathered buckets, just below `mid`: the largest of `lower`.
    let before = if mid == 0 {
        None
    } else {
        lower.iter().copied().max()
    };
    (before, *upper)
}

/// The median of `v` (mean of the two middle values for an even length), reordering `v`.
fn median_in_place(v: &mut [f64]) -> f64 {
    let n = v.len();
    let mid = n / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    let upper = *m;
    if n % 2 == 1 {
        upper
    } else {
        let lower = v[..mid].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lower + upper)
    }
}

/// One sample in the delay line.
#[derive(Debug, Clone, Copy)]
struct Held {
    x: f64,
    t_s: f64,
    flagged: bool,
}

/// `mode = "exclude"`: a delay line of `max_interp_samples + 2` samples behind a
/// [`QaDetector`]. A flagged stretch is replaced by the straight line between the last sample
/// let out (good or replaced) and the first later good sample whose flags are final; a stretch
/// with no such neighbour inside the line (longer than `max_interp_samples`, at a segment's
/// start or end, or flagged after its samples left: the first block's spikes) is let out as
/// it is, only flagged. Samples leave in order, each exactly once.
#[derive(Debug, Clone)]
pub struct QaCleaner {
    line: std::collections::VecDeque<Held>,
    /// Index of `line[0]` from the segment's first sample.
    front: u64,
    cap: usize,
    /// The last sample let out, if it is good or replaced: (index, value).
    left: Option<(u64, f64)>,
    replaced: u64,
}

impl QaCleaner {
    /// A delay line for stretches of up to `max_interp_samples`.
    pub fn new(max_interp_samples: usize) -> Self {
        let cap = max_interp_samples + 2;
        QaCleaner {
            line: std::collections::VecDeque::with_capacity(cap + 1),
            front: 0,
            cap,
            left: None,
            replaced: 0,
        }
    }

    /// Samples replaced so far.
    pub fn replaced(&self) -> u64 {
        self.replaced
    }

    /// Take sample `x` at `t_s` with what the detector flagged for it (`flagged`, and
    /// `pending_from`: [`QaDetector::pending_from`] after the push); `out(x, t_s)` gets every
    /// sample that leaves the line, in order.
    #[inline]
    pub fn push(
        &mut self,
        x: f64,
        t_s: f64,
        flagged: Flagged,
        pending_from: u64,
        out: impl FnMut(f64, f64),
    ) {
        self.line.push_back(Held {
            x,
            t_s,
            flagged: false,
        });
        let back = self.front + self.line.len() as u64 - 1;
        if let Some(i) = flagged.spike {
            self.mark(i, i);
        }
        if let Some((a, b)) = flagged.run {
            self.mark(a, b.min(back));
        }
        self.drain(pending_from, out);
    }

    /// Let out everything (the segment ends).
    pub fn flush(&mut self, out: impl FnMut(f64, f64)) {
        self.drain(u64::MAX, out);
        self.left = None;
    }

    fn mark(&mut self, from: u64, to: u64) {
        for i in from.max(self.front)..=to {
            if let Some(h) = self.line.get_mut((i - self.front) as usize) {
                h.flagged = true;
            }
        }
    }

    fn drain(&mut self, pending_from: u64, mut out: impl FnMut(f64, f64)) {
        while let Some(&h) = self.line.front() {
            let forced = self.line.len() > self.cap || pending_from == u64::MAX;
            if !h.flagged {
                if self.front >= pending_from && !forced {
                    return;
                }
                self.emit_one(true, &mut out);
                continue;
            }
            // The first later good sample with final flags.
            let right = self
                .line
                .iter()
                .enumerate()
                .skip(1)
                .find(|(_, g)| !g.flagged)
                .map(|(k, g)| (self.front + k as u64, g.x))
                .filter(|(j, _)| *j < pending_from);
            match (self.left, right) {
                (Some((il, xl)), Some((ir, xr))) => {
                    while self.front < ir {
                        let h = self.line.pop_front().expect("front below ir is held");
                        let y = xl + (xr - xl) * ((self.front - il) as f64 / (ir - il) as f64);
                        out(y, h.t_s);
                        self.left = Some((self.front, y));
                        self.front += 1;
                        self.replaced += 1;
                    }
                }
                (_, Some(_)) => self.emit_one(false, &mut out),
                (_, None) if forced || self.line.len() >= self.cap => {
                    self.emit_one(false, &mut out)
                }
                (_, None) => return,
            }
        }
    }

    /// Let the front sample out as it is (`good`: it may be a left neighbour).
    fn emit_one(&mut self, good: bool, out: &mut impl FnMut(f64, f64)) {
        let h = self.line.pop_front().expect("a held sample");
        out(h.x, h.t_s);
        self.left = good.then_some((self.front, h.x));
        self.front += 1;
    }
}

#[cfg(test)]
mod tests;
