//! ISO 2631-1:1997 Annex A frequency weightings as cascaded digital biquads.
//!
//! Each weighting is the product of up to four analog sections (Annex A, eqs. A.1–A.4), with
//! `p = j·2πf`:
//!
//! * band-limiting high pass `H_h = 1 / (1 + √2·ω1/p + (ω1/p)²)`,
//! * band-limiting low pass `H_l = 1 / (1 + √2·p/ω2 + (p/ω2)²)`,
//! * acceleration–velocity transition `H_t = (1 + p/ω3) / (1 + p/(Q4·ω4) + (p/ω4)²)`,
//! * upward step `H_s = (1 + p/(Q5·ω5) + (p/ω5)²) / (1 + p/(Q6·ω6) + (p/ω6)²) · (ω5/ω6)²`,
//!
//! with the parameters of Table A.2 (an infinite frequency removes its term).
//!
//! Each analog section becomes one biquad by the bilinear transform
//! `p = K·(1 − z⁻¹)/(1 + z⁻¹)`, pre-warped so that the digital response equals the analog one
//! exactly at the section's characteristic frequency: `K = ω_c / tan(ω_c / (2·fs))`. Numerator
//! and denominator of a section are pre-warped separately (each at its own `f`), which keeps the
//! zeros *and* the poles of the transition and step sections at their analog natural
//! frequencies. Filters run as transposed direct form II in `f64`.
//!
//! **Poles near or above Nyquist.** The pre-warp frequency of a polynomial is capped at
//! [`PREWARP_CAP_FRACTION`]`·fs`. Only the 100 Hz band-limiting low pass (Wk, Wd, Wc, We, Wj)
//! reaches the cap, for `fs < 250 Hz`. There the digital section matches the analog one exactly at
//! the cap frequency, is a little flatter below it, and falls to zero at Nyquist (the bilinear
//! transform maps `f = ∞` to Nyquist).
//!
//! **Accuracy (measured, tests/models/iso2631.rs).** At fs ≥ 1 kHz the digital weighting is within
//! 0.15 dB of Table 3 at every band 0.1–80 Hz (worst near 80 Hz, where the bilinear transform
//! compresses the 1/f asymptote). At low rates the same warping limits the ±0.5 dB agreement to
//! bands ≤ fs/8 (25 Hz at 200 Hz, 12.5 Hz at 100 Hz); bands above Nyquist cannot be represented.

use nalgebra::Complex;

use crate::lanes::Lanes;

use super::{Iso2631Error, Weighting, MAX_SAMPLE_RATE_HZ, MIN_SAMPLE_RATE_HZ};

/// Pre-warp frequencies are capped at this fraction of the sample rate (see the module docs).
pub const PREWARP_CAP_FRACTION: f64 = 0.4;

/// A biquad's coefficients in `N` lanes (`na1 = −a1`, `na2 = −a2` for the fused form). Width 1
/// is [`Biquad`]; the sweep ([`crate::sweep`]) runs one variant per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BiquadCoef<const N: usize> {
    b0: Lanes<N>,
    b1: Lanes<N>,
    b2: Lanes<N>,
    a1: Lanes<N>,
    a2: Lanes<N>,
    na1: Lanes<N>,
    na2: Lanes<N>,
}

impl<const N: usize> BiquadCoef<N> {
    /// Normalised coefficients (`a0 = 1`) in every lane.
    pub(crate) fn splat(b: [f64; 3], a: [f64; 2]) -> Self {
        Self {
            b0: Lanes::splat(b[0]),
            b1: Lanes::splat(b[1]),
            b2: Lanes::splat(b[2]),
            a1: Lanes::splat(a[0]),
            a2: Lanes::splat(a[1]),
            na1: Lanes::splat(-a[0]),
            na2: Lanes::splat(-a[1]),
        }
    }

    /// The identity section `y = 1·x` (pads shorter cascades; leaves magnitudes unchanged).
    pub(crate) fn identity() -> Self {
        Self::splat([1.0, 0.0, 0.0], [0.0, 0.0])
    }
}

/// Transposed direct form II state of a biquad in `N` lanes:
/// `y = b0·x + s1; s1 = b1·x − a1·y + s2; s2 = b2·x − a2·y`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct BiquadState<const N: usize> {
    s1: Lanes<N>,
    s2: Lanes<N>,
}

impl<const N: usize> BiquadState<N> {
    /// Filter one sample per lane. `FUSED`: with multiply-adds (one rounding each; only in code
    /// compiled with the `fma` target feature, see [`crate::sweep`]).
    #[inline(always)]
    pub(crate) fn push<const FUSED: bool>(&mut self, c: &BiquadCoef<N>, x: Lanes<N>) -> Lanes<N> {
        if FUSED {
            let y = c.b0.mul_add(x, self.s1);
            self.s1 = c.na1.mul_add(y, c.b1.mul_add(x, self.s2));
            self.s2 = c.na2.mul_add(y, c.b2 * x);
            return y;
        }
        let y = c.b0 * x + self.s1;
        self.s1 = c.b1 * x - c.a1 * y + self.s2;
        self.s2 = c.b2 * x - c.a2 * y;
        y
    }
}

/// One second-order section, transposed direct form II:
/// `y = b0·x + s1; s1 = b1·x − a1·y + s2; s2 = b2·x − a2·y` (the lane code at width 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Biquad {
    coef: BiquadCoef<1>,
    state: BiquadState<1>,
}

impl Biquad {
    /// A section from normalised coefficients (`a0 = 1`), zero state.
    pub fn new(b: [f64; 3], a: [f64; 2]) -> Self {
        Self {
            coef: BiquadCoef::splat(b, a),
            state: BiquadState::default(),
        }
    }

    /// Filter one sample.
    #[inline(always)]
    pub fn push(&mut self, x: f64) -> f64 {
        self.state.push::<false>(&self.coef, Lanes([x])).0[0]
    }

    /// Normalised coefficients `([b0, b1, b2], [a1, a2])`.
    pub fn coefficients(&self) -> ([f64; 3], [f64; 2]) {
        let c = &self.coef;
        ([c.b0.0[0], c.b1.0[0], c.b2.0[0]], [c.a1.0[0], c.a2.0[0]])
    }

    /// The coefficients in `N` lanes.
    pub(crate) fn lanes<const N: usize>(&self) -> BiquadCoef<N> {
        let (b, a) = self.coefficients();
        BiquadCoef::splat(b, a)
    }

    /// Zero the state.
    pub fn reset(&mut self) {
        self.state = BiquadState::default();
    }

    /// Complex response `H(e^{jω})` at `ω = 2πf/fs`.
    pub fn response(&self, f_hz: f64, sample_rate_hz: f64) -> Complex<f64> {
        let ([b0, b1, b2], [a1, a2]) = self.coefficients();
        let w = 2.0 * std::f64::consts::PI * f_hz / sample_rate_hz;
        let z1 = Complex::from_polar(1.0, -w);
        let z2 = z1 * z1;
        let num = b0 + z1 * b1 + z2 * b2;
        let den = Complex::new(1.0, 0.0) + z1 * a1 + z2 * a2;
        num / den
    }
}

/// `1/ω` for a frequency in Hz (0 for an infinite frequency, which removes the term).
fn inv_omega(f_hz: f64) -> f64 {
    if f_hz.is_finite() {
        1.0 / (2.0 * std::f64::consts::PI * f_hz)
    } else {
        0.0
    }
}

/// One analog section `N(p)/D(p)` with `N = n0 + n1·p + n2·p²`, `D = d0 + d1·p + d2·p²`, and the
/// frequencies (Hz) at which numerator and denominator are pre-warped.
#[derive(Clone, Copy, Debug)]
pub(crate) struct AnalogSection {
    pub(crate) num: [f64; 3],
    pub(crate) num_prewarp_hz: f64,
    pub(crate) den: [f64; 3],
    pub(crate) den_prewarp_hz: f64,
}

impl AnalogSection {
    fn response(&self, f_hz: f64) -> Complex<f64> {
        let p = Complex::new(0.0, 2.0 * std::f64::consts::PI * f_hz);
        let n = self.num[0] + p * self.num[1] + p * p * self.num[2];
        let d = self.den[0] + p * self.den[1] + p * p * self.den[2];
        n / d
    }

    /// Bilinear transform of each polynomial (both multiplied by `(1 + z⁻¹)²`).
    pub(crate) fn to_biquad(self, sample_rate_hz: f64) -> Biquad {
        let warp = |f_hz: f64| -> f64 {
            let cap = PREWARP_CAP_FRACTION * sample_rate_hz;
            let f = if f_hz.is_finite() && f_hz > 0.0 {
                f_hz.min(cap)
            } else {
                cap
            };
            let w = 2.0 * std::f64::consts::PI * f;
            w / (w / (2.0 * sample_rate_hz)).tan()
        };
        let map = |c: [f64; 3], k: f64| -> [f64; 3] {
            let k2 = k * k;
            [
                c[0] + c[1] * k + c[2] * k2,
                2.0 * c[0] - 2.0 * c[2] * k2,
                c[0] - c[1] * k + c[2] * k2,
            ]
        };
        let n = map(self.num, warp(self.num_prewarp_hz));
        let d = map(self.den, warp(self.den_prewarp_hz));
        Biquad::new(
            [n[0] / d[0], n[1] / d[0], n[2] / d[0]],
            [d[1] / d[0], d[2] / d[0]],
        )
    }
}

/// Table A.2 parameters of one weighting. `f64::INFINITY` removes a term.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnnexAParameters {
    pub f1_hz: f64,
    pub f2_hz: f64,
    pub f3_hz: f64,
    pub f4_hz: f64,
    pub q4: f64,
    pub f5_hz: f64,
    pub q5: f64,
    pub f6_hz: f64,
    pub q6: f64,
}

impl Weighting {
    /// ISO 2631-1:1997 Table A.2 parameters.
    pub fn parameters(&self) -> AnnexAParameters {
        const INF: f64 = f64::INFINITY;
        let (f1_hz, f2_hz, f3_hz, f4_hz, q4, f5_hz, q5, f6_hz, q6) = match self {
            Weighting::Wk => (0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
            Weighting::Wd => (0.4, 100.0, 2.0, 2.0, 0.63, INF, 1.0, INF, 1.0),
            Weighting::Wf => (0.08, 0.63, INF, 0.25, 0.86, 0.0625, 0.80, 0.1, 0.80),
            Weighting::Wc => (0.4, 100.0, 8.0, 8.0, 0.63, INF, 1.0, INF, 1.0),
            Weighting::We => (0.4, 100.0, 1.0, 1.0, 0.63, INF, 1.0, INF, 1.0),
            Weighting::Wj => (0.4, 100.0, INF, INF, 1.0, 3.75, 0.91, 5.32, 0.91),
        };
        AnnexAParameters {
            f1_hz,
            f2_hz,
            f3_hz,
            f4_hz,
            q4,
            f5_hz,
            q5,
            f6_hz,
            q6,
        }
    }

    /// The analog sections of Annex A (transition and step only when their frequencies are finite).
    fn sections(&self) -> Vec<AnalogSection> {
        let p = self.parameters();
        let s2 = std::f64::consts::SQRT_2;
        let (i1, i2) = (inv_omega(p.f1_hz), inv_omega(p.f2_hz));
        // High pass: p²/ω1² / (1 + √2·p/ω1 + p²/ω1²), identical to eq. A.1.
        let mut out = vec![
            AnalogSection {
                num: [0.0, 0.0, i1 * i1],
                num_prewarp_hz: p.f1_hz,
                den: [1.0, s2 * i1, i1 * i1],
                den_prewarp_hz: p.f1_hz,
            },
            AnalogSection {
                num: [1.0, 0.0, 0.0],
                num_prewarp_hz: p.f2_hz,
                den: [1.0, s2 * i2, i2 * i2],
                den_prewarp_hz: p.f2_hz,
            },
        ];
        if p.f4_hz.is_finite() {
            let (i3, i4) = (inv_omega(p.f3_hz), inv_omega(p.f4_hz));
            out.push(AnalogSection {
                num: [1.0, i3, 0.0],
                num_prewarp_hz: p.f3_hz,
                den: [1.0, i4 / p.q4, i4 * i4],
                den_prewarp_hz: p.f4_hz,
            });
        }
        if p.f5_hz.is_finite() && p.f6_hz.is_finite() {
            let (i5, i6) = (inv_omega(p.f5_hz), inv_omega(p.f6_hz));
            let gain = (p.f5_hz / p.f6_hz).powi(2);
            out.push(AnalogSection {
                num: [gain, gain * i5 / p.q5, gain * i5 * i5],
                num_prewarp_hz: p.f5_hz,
                den: [1.0, i6 / p.q6, i6 * i6],
                den_prewarp_hz: p.f6_hz,
            });
        }
        out
    }

    /// Analog transfer function `H(j·2πf) = H_h·H_l·H_t·H_s` (Annex A).
    pub fn analog_response(&self, f_hz: f64) -> Complex<f64> {
        self.sections()
            .iter()
            .fold(Complex::new(1.0, 0.0), |h, s| h * s.response(f_hz))
    }

    /// `|H(j·2πf)|` of [`Weighting::analog_response`].
    pub fn analog_magnitude(&self, f_hz: f64) -> f64 {
        self.analog_response(f_hz).norm()
    }
}

/// Maximum number of sections of any weighting.
pub(crate) const MAX_SECTIONS: usize = 4;

/// A weighting cascade's coefficients in `N` lanes, padded to [`MAX_SECTIONS`] with identity
/// sections (`y = 1·x + 0`, which leave the outputs' magnitudes unchanged).
pub(crate) type Cascade<const N: usize> = [BiquadCoef<N>; MAX_SECTIONS];
/// The state of a [`Cascade`].
pub(crate) type CascadeState<const N: usize> = [BiquadState<N>; MAX_SECTIONS];

/// A streaming ISO 2631-1 weighting filter: the Annex A cascade as pre-warped biquads.
#[derive(Clone, Debug)]
pub struct WeightingFilter {
    weighting: Weighting,
    sample_rate_hz: f64,
    sections: [Biquad; MAX_SECTIONS],
    len: usize,
}

impl WeightingFilter {
    /// Build the filter for `w` at `sample_rate_hz` (100 Hz – 10 kHz).
    pub fn new(w: Weighting, sample_rate_hz: f64) -> Result<Self, Iso2631Error> {
        if !(MIN_SAMPLE_RATE_HZ..=MAX_SAMPLE_RATE_HZ).contains(&sample_rate_hz) {
            return Err(Iso2631Error::SampleRate { sample_rate_hz });
        }
        let analog = w.sections();
        let mut sections = [Biquad::new([1.0, 0.0, 0.0], [0.0, 0.0]); MAX_SECTIONS];
        for (slot, s) in sections.iter_mut().zip(&analog) {
            *slot = s.to_biquad(sample_rate_hz);
        }
        Ok(Self {
            weighting: w,
            sample_rate_hz,
            sections,
            len: analog.len(),
        })
    }

    /// Filter one acceleration sample (m/s²), returning the weighted one.
    #[inline]
    pub fn push(&mut self, x: f64) -> f64 {
        self.sections[..self.len]
            .iter_mut()
            .fold(x, |acc, s| s.push(acc))
    }

    /// The cascade's sections, input first.
    pub fn sections(&self) -> &[Biquad] {
        &self.sections[..self.len]
    }

    /// The cascade's coefficients in `N` lanes, padded with identity sections.
    pub(crate) fn cascade<const N: usize>(&self) -> Cascade<N> {
        let mut c = [BiquadCoef::identity(); MAX_SECTIONS];
        for (c, b) in c.iter_mut().zip(self.sections()) {
            *c = b.lanes();
        }
        c
    }

    /// Digital magnitude `|H(e^{j·2πf/fs})|`.
    pub fn magnitude(&self, f_hz: f64) -> f64 {
        self.response(f_hz).norm()
    }

    /// Digital complex response at `f_hz`.
    pub fn response(&self, f_hz: f64) -> Complex<f64> {
        self.sections[..self.len]
            .iter()
            .fold(Complex::new(1.0, 0.0), |h, s| {
                h * s.response(f_hz, self.sample_rate_hz)
            })
    }

    /// Zero the filter state.
    pub fn reset(&mut self) {
        self.sections.iter_mut().for_each(Biquad::reset);
    }

    /// The weighting this filter realises.
    pub fn weighting(&self) -> Weighting {
        self.weighting
    }

    /// The sample rate it was built for.
    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }
}
