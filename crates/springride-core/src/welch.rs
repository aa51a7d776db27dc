//! Streaming Welch power spectral density (Welch 1967, *IEEE Trans. Audio Electroacoust.* 15(2)).
//!
//! Matches `scipy.signal.welch(x, fs, window='hann', nperseg=N, noverlap=N//2,
//! detrend='constant', scaling='density', return_onesided=True, average='mean')`:
//! periodic ("DFT-even") Hann window `w[n] = ½ − ½ cos(2πn/N)`, segments advanced by
//! `N − ⌊N/2⌋` samples, each segment's mean removed (scipy's default `detrend='constant'`),
//! `P[k] = c |Σ w[n] x[n] e^{−2πikn/N}|² / (fs Σ w²)` with `c = 2` except at DC and (for even N)
//! Nyquist, averaged over segments. Units: input units² / Hz. A trailing partial segment is not
//! used (as scipy). Memory: one segment buffer, FFT scratch and the accumulator.

use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};

/// Invalid Welch configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WelchError {
    #[error("sample_rate_hz must be > 0 and finite, got {0}")]
    SampleRate(f64),
    #[error("segment_len must be >= 4, got {0}")]
    SegmentLen(usize),
}

/// A one-sided power spectral density.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Psd {
    /// Bin frequencies `k fs / N`, Hz, k = 0..=N/2.
    pub freq_hz: Vec<f64>,
    /// Density, units²/Hz. All zeros when `segments == 0`.
    pub density: Vec<f64>,
    /// Number of averaged segments.
    pub segments: u64,
}

impl Psd {
    /// Bin spacing, Hz.
    pub fn df_hz(&self) -> f64 {
        if self.freq_hz.len() > 1 {
            self.freq_hz[1] - self.freq_hz[0]
        } else {
            0.0
        }
    }

    /// Power in `[lo_hz, hi_hz]` by the rectangle rule `Σ P[k] Δf` over bins inside the band;
    /// over the whole range it equals the (detrended) variance by Parseval.
    pub fn band_power(&self, lo_hz: f64, hi_hz: f64) -> f64 {
        let df = self.df_hz();
        self.freq_hz
            .iter()
            .zip(&self.density)
            .filter(|(f, _)| **f >= lo_hz && **f <= hi_hz)
            .map(|(_, p)| p * df)
            .sum()
    }

    /// Frequency of the largest density at or above `min_hz`.
    pub fn peak_frequency_hz(&self, min_hz: f64) -> Option<f64> {
        if self.segments == 0 {
            return None;
        }
        self.freq_hz
            .iter()
            .zip(&self.density)
            .filter(|(f, _)| **f >= min_hz)
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(f, _)| *f)
    }
}

/// Streaming Welch estimator (see the module docs).
#[derive(Clone)]
pub struct Welch {
    sample_rate_hz: f64,
    segment_len: usize,
    step: usize,
    window: Vec<f64>,
    window_power: f64,
    fft: Arc<dyn RealToComplex<f64>>,
    buffer: Vec<f64>,
    filled: usize,
    input: Vec<f64>,
    spectrum: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
    accum: Vec<f64>,
    segments: u64,
    rejected: u64,
}

impl std::fmt::Debug for Welch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Welch")
            .field("sample_rate_hz", &self.sample_rate_hz)
            .field("segment_len", &self.segment_len)
            .field("segments", &self.segments)
            .finish_non_exhaustive()
    }
}

impl Welch {
    /// A Welch estimator with `segment_len`-sample Hann segments and 50 % overlap.
    pub fn new(sample_rate_hz: f64, segment_len: usize) -> Result<Self, WelchError> {
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
            return Err(WelchError::SampleRate(sample_rate_hz));
        }
        if segment_len < 4 {
            return Err(WelchError::SegmentLen(segment_len));
        }
        let n = segment_len;
        let window: Vec<f64> = (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
            .collect();
        let window_power = window.iter().map(|w| w * w).sum();
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(n);
        let input = fft.make_input_vec();
        let spectrum = fft.make_output_vec();
        let scratch = fft.make_scratch_vec();
        Ok(Welch {
            sample_rate_hz,
            segment_len: n,
            step: n - n / 2,
            window,
            window_power,
            buffer: vec![0.0; n],
            filled: 0,
            accum: vec![0.0; n / 2 + 1],
            input,
            spectrum,
            scratch,
            fft,
            segments: 0,
            rejected: 0,
        })
    }

    /// Adds one sample. Non-finite values are counted ([`Self::rejected`]) and skipped.
    #[inline]
    pub fn push(&mut self, x: f64) {
        if !x.is_finite() {
            self.rejected += 1;
            return;
        }
        self.buffer[self.filled] = x;
        self.filled += 1;
        if self.filled == self.segment_len {
            self.process_segment();
            self.buffer.copy_within(self.step.., 0);
            self.filled -= self.step;
        }
    }

    fn process_segment(&mut self) {
        let n = self.segment_len;
        let mean = self.buffer.iter().sum::<f64>() / n as f64;
        for ((dst, &x), &w) in self.input.iter_mut().zip(&self.buffer).zip(&self.window) {
            *dst = (x - mean) * w;
        }
        // Lengths come from the planner itself, so this cannot fail.
        if self
            .fft
            .process_with_scratch(&mut self.input, &mut self.spectrum, &mut self.scratch)
            .is_err()
        {
            return;
        }
        for (acc, c) in self.accum.iter_mut().zip(&self.spectrum) {
            *acc += c.norm_sqr();
        }
        self.segments += 1;
    }

    /// Number of complete segments averaged so far.
    pub fn segments(&self) -> u64 {
        self.segments
    }

    /// Non-finite samples skipped.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Segment length N.
    pub fn segment_len(&self) -> usize {
        self.segment_len
    }

    /// Sample rate, Hz.
    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    /// The current estimate (readable any time).
    pub fn psd(&self) -> Psd {
        let n = self.segment_len;
        let nb = n / 2 + 1;
        let freq_hz = (0..nb)
            .map(|k| k as f64 * self.sample_rate_hz / n as f64)
            .collect();
        let mut density = vec![0.0; nb];
        if self.segments > 0 {
            let scale = 1.0 / (self.sample_rate_hz * self.window_power * self.segments as f64);
            for (k, (d, a)) in density.iter_mut().zip(&self.accum).enumerate() {
                let one_sided = if k == 0 || (n % 2 == 0 && k == nb - 1) {
                    1.0
                } else {
                    2.0
                };
                *d = a * scale * one_sided;
            }
        }
        Psd {
            freq_hz,
            density,
            segments: self.segments,
        }
    }

    /// Frequency of the PSD maximum at or above `min_hz`; `None` before the first segment.
    pub fn peak_frequency_hz(&self, min_hz: f64) -> Option<f64> {
        self.psd().peak_frequency_hz(min_hz)
    }
}
