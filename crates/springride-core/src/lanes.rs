//! `N` independent `f64` lanes with element-wise arithmetic, for running one model over several
//! stiffness variants at once ([`crate::sweep`]).
//!
//! Every operation is the IEEE-754 scalar operation applied lane by lane (no reassociation), so
//! a lane computes bit for bit what the scalar model computes; the compiler turns the fixed-size
//! loops into SIMD instructions (`#[inline(always)]` lets them inherit the caller's target
//! features, e.g. AVX2). The one exception is [`Lanes::mul_add`], the fused `a·b + c` (one
//! rounding), which is only fast in code compiled with the `fma` target feature.

use std::ops::{Add, AddAssign, Mul, Neg, Sub};

/// `N` lanes of `f64`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct Lanes<const N: usize>(pub [f64; N]);

/// A lane mask: all bits set (true) or clear (false) per lane, as SIMD compares produce.
pub type Mask<const N: usize> = [u64; N];

const TRUE: u64 = u64::MAX;

impl<const N: usize> Default for Lanes<N> {
    fn default() -> Self {
        Self([0.0; N])
    }
}

impl<const N: usize> Lanes<N> {
    /// Every lane `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        Self([x; N])
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut out = self.0;
        for v in &mut out {
            *v = f(*v);
        }
        Self(out)
    }

    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut out = self.0;
        for (v, w) in out.iter_mut().zip(o.0) {
            *v = f(*v, w);
        }
        Self(out)
    }

    #[inline(always)]
    fn cmp(self, o: Self, f: impl Fn(f64, f64) -> bool) -> Mask<N> {
        let mut m = [0; N];
        for ((m, a), b) in m.iter_mut().zip(self.0).zip(o.0) {
            *m = if f(a, b) { TRUE } else { 0 };
        }
        m
    }

    /// Lane-wise `f64::max` (equal to it for non-NaN lanes).
    #[inline(always)]
    pub fn max(self, o: Self) -> Self {
        self.zip(o, |a, b| if a > b { a } else { b })
    }

    /// Lane-wise `f64::min` (equal to it for non-NaN lanes).
    #[inline(always)]
    pub fn min(self, o: Self) -> Self {
        self.zip(o, |a, b| if a < b { a } else { b })
    }

    /// Lane-wise `|x|`.
    #[inline(always)]
    pub fn abs(self) -> Self {
        self.map(f64::abs)
    }

    /// `self > o` per lane.
    #[inline(always)]
    pub fn gt(self, o: Self) -> Mask<N> {
        self.cmp(o, |a, b| a > b)
    }

    /// Lane-wise `!(a >= b)`: `a < b`, or either is NaN.
    #[inline(always)]
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN is "not ≥" on purpose
    pub fn not_ge(self, o: Self) -> Mask<N> {
        self.cmp(o, |a, b| !(a >= b))
    }

    /// `self == o` per lane.
    #[inline(always)]
    pub fn eq(self, o: Self) -> Mask<N> {
        self.cmp(o, |a, b| a == b)
    }

    /// Lanes that do not hold a finite value.
    #[inline(always)]
    pub fn not_finite(self) -> Mask<N> {
        self.cmp(Self::splat(f64::INFINITY), |a, inf| {
            a.abs() >= inf || a.is_nan()
        })
    }

    /// Lanes that hold a finite value.
    #[inline(always)]
    pub fn finite(self) -> Mask<N> {
        self.cmp(Self::splat(f64::INFINITY), |a, inf| a.abs() < inf)
    }

    /// `m ? a : b` per lane.
    #[inline(always)]
    pub fn select(m: Mask<N>, a: Self, b: Self) -> Self {
        let mut out = b.0;
        for ((v, m), a) in out.iter_mut().zip(m).zip(a.0) {
            *v = f64::from_bits((a.to_bits() & m) | (v.to_bits() & !m));
        }
        Self(out)
    }

    /// Fused `self·b + c` per lane (`f64::mul_add`, one rounding). Call it only from code
    /// compiled with the `fma` target feature: elsewhere it is a library call per lane.
    #[inline(always)]
    pub fn mul_add(self, b: Self, c: Self) -> Self {
        let mut out = self.0;
        for ((v, b), c) in out.iter_mut().zip(b.0).zip(c.0) {
            *v = v.mul_add(b, c);
        }
        Self(out)
    }

    /// Kahan–Babuška (Neumaier) compensated `sum += x` per lane: `c` collects the exact
    /// rounding error of each `sum + x`, computed branch-free by Knuth's TwoSum (the same value
    /// Neumaier's branch on `|sum| ≥ |x|` gives, and it vectorises).
    #[inline(always)]
    pub fn add_compensated(sum: &mut Self, c: &mut Self, x: Self) {
        let t = *sum + x;
        let bp = t - *sum;
        *c += (*sum - (t - bp)) + (x - bp);
        *sum = t;
    }
}

/// Lane-wise `a || b`.
#[inline(always)]
pub fn or<const N: usize>(a: Mask<N>, b: Mask<N>) -> Mask<N> {
    let mut m = a;
    for (m, b) in m.iter_mut().zip(b) {
        *m |= b;
    }
    m
}

/// Lane-wise `a && b`.
#[inline(always)]
pub fn and<const N: usize>(a: Mask<N>, b: Mask<N>) -> Mask<N> {
    let mut m = a;
    for (m, b) in m.iter_mut().zip(b) {
        *m &= b;
    }
    m
}

/// Lane-wise `a && !b`.
#[inline(always)]
pub fn and_not<const N: usize>(a: Mask<N>, b: Mask<N>) -> Mask<N> {
    let mut m = a;
    for (m, b) in m.iter_mut().zip(b) {
        *m &= !b;
    }
    m
}

/// Whether any lane is set.
#[inline(always)]
pub fn any<const N: usize>(m: Mask<N>) -> bool {
    m.iter().fold(0, |acc, &b| acc | b) != 0
}

/// Whether lane `j` is set.
#[inline(always)]
pub fn lane<const N: usize>(m: &Mask<N>, j: usize) -> bool {
    m[j] != 0
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.zip(o, |a, b| a $op b)
            }
        }
        impl<const N: usize> $tr<f64> for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: f64) -> Self {
                self.map(|a| a $op o)
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);

impl<const N: usize> Mul<Lanes<N>> for f64 {
    type Output = Lanes<N>;
    #[inline(always)]
    fn mul(self, o: Lanes<N>) -> Lanes<N> {
        o.map(|b| self * b)
    }
}

impl<const N: usize> AddAssign for Lanes<N> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<const N: usize> Neg for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_match_scalar_operations() {
        let a = Lanes([1.5, -2.0, 0.25, 1e300]);
        let b = Lanes([0.5, 3.0, -0.25, 1e300]);
        assert_eq!((a + b).0, [2.0, 1.0, 0.0, 2e300]);
        assert_eq!((a - b).0, [1.0, -5.0, 0.5, 0.0]);
        assert_eq!((a * b).0[3], f64::INFINITY);
        assert_eq!(a.max(b).0, [1.5, 3.0, 0.25, 1e300]);
        assert_eq!(a.min(b).0, [0.5, -2.0, -0.25, 1e300]);
        assert_eq!((a * b).finite(), [TRUE, TRUE, TRUE, 0]);
        assert_eq!((a * b).not_finite(), [0, 0, 0, TRUE]);
        assert_eq!(Lanes::select([TRUE, 0, TRUE, 0], a, b).0[..2], [1.5, 3.0]);
        assert!(any(a.gt(b)) && !any(Lanes::<4>::splat(0.0).gt(Lanes::splat(1.0))));
    }

    #[test]
    fn mul_add_rounds_once() {
        // 1 + 2⁻³⁰ squared: the 2⁻⁶⁰ term is lost by a separate multiply, kept by the fused one.
        let x = Lanes::<4>::splat(1.0 + 2f64.powi(-30));
        let minus_one = Lanes::splat(-1.0);
        let fused = x.mul_add(x, minus_one).0[0];
        assert_eq!(fused, 2f64.powi(-29) + 2f64.powi(-60));
        assert_eq!((x * x + minus_one).0[0], 2f64.powi(-29));
    }

    #[test]
    fn compensated_sum_matches_neumaier() {
        // Neumaier's branching form, written out here as the reference.
        let xs = [1e16, 1.0, -1e16, 3.0, 1e-3, -2.5e15, 7.0];
        let (mut s, mut c) = (Lanes::<4>::default(), Lanes::<4>::default());
        let (mut ss, mut cs) = (0.0f64, 0.0f64);
        for &x in &xs {
            Lanes::add_compensated(&mut s, &mut c, Lanes::splat(x));
            let t = ss + x;
            cs += if ss.abs() >= x.abs() {
                (ss - t) + x
            } else {
                (x - t) + ss
            };
            ss = t;
        }
        assert_eq!(s.0[0], ss);
        assert_eq!(c.0[2], cs);
    }
}
