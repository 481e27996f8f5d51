//! The arithmetic the force loops are written in, so that each is written
//! once and runs either portably or with explicit vector instructions.
//!
//! [`Real`] is what an effect's force and the integrator need (the four
//! operations, a fused multiply-add, a square root, a compare-and-select);
//! [`Lane`] adds loading and storing `L` lanes. Implementations: `f64` (one
//! value), [`Pack`] (`L` values, one at a time, left to the compiler) and,
//! on x86-64, `Avx4` (four values in one AVX2 register, with FMA). All
//! perform the same IEEE operations in the same order, so a loop gives
//! identical results, bit for bit, in every implementation.

use std::ops::{Add, Div, Mul, Sub};

/// A number, or a vector of numbers operated on lane by lane.
pub trait Real: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> {
    /// Every lane set to `v`.
    fn splat(v: f64) -> Self;
    /// The correctly rounded square root.
    fn sqrt(self) -> Self;
    /// `max(self, 0)` as `if self > 0 { self } else { 0 }` (so NaN gives 0).
    fn positive_part(self) -> Self;
    /// `if self > t { a } else { 0 }`.
    fn above(self, t: Self, a: Self) -> Self;
    /// `if self < t { a } else { 0 }`.
    fn below(self, t: Self, a: Self) -> Self;
    /// `if self > o { self } else { o }` (so a NaN `self` gives `o`).
    fn max(self, o: Self) -> Self;
    /// `self * a + b` with one rounding (a fused multiply-add).
    fn mul_add(self, a: Self, b: Self) -> Self;
}

/// `L` lanes of numbers kept in memory as `[f64; L]`.
pub trait Lane<const L: usize>: Real {
    /// Read `L` lanes.
    fn load(a: &[f64; L]) -> Self;
    /// Write `L` lanes.
    fn store(self, a: &mut [f64; L]);
    /// Bit `l` set where lane `l` is `>= t`.
    fn at_least(self, t: Self) -> u32;
}

impl Real for f64 {
    #[inline(always)]
    fn splat(v: f64) -> f64 {
        v
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn positive_part(self) -> f64 {
        if self > 0.0 {
            self
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn above(self, t: f64, a: f64) -> f64 {
        if self > t {
            a
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn below(self, t: f64, a: f64) -> f64 {
        if self < t {
            a
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn max(self, o: f64) -> f64 {
        if self > o {
            self
        } else {
            o
        }
    }
    #[inline(always)]
    fn mul_add(self, a: f64, b: f64) -> f64 {
        f64::mul_add(self, a, b)
    }
}

/// `L` numbers operated on one at a time (the compiler may vectorise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pack<const L: usize>(pub [f64; L]);

macro_rules! pack_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const L: usize> $tr for Pack<L> {
            type Output = Pack<L>;
            #[inline(always)]
            fn $f(self, o: Pack<L>) -> Pack<L> {
                Pack(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
pack_op!(Add, add, +);
pack_op!(Sub, sub, -);
pack_op!(Mul, mul, *);
pack_op!(Div, div, /);

impl<const L: usize> Real for Pack<L> {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Pack([v; L])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Pack(self.0.map(f64::sqrt))
    }
    #[inline(always)]
    fn positive_part(self) -> Self {
        Pack(self.0.map(Real::positive_part))
    }
    #[inline(always)]
    fn above(self, t: Self, a: Self) -> Self {
        Pack(std::array::from_fn(|l| self.0[l].above(t.0[l], a.0[l])))
    }
    #[inline(always)]
    fn below(self, t: Self, a: Self) -> Self {
        Pack(std::array::from_fn(|l| self.0[l].below(t.0[l], a.0[l])))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        Pack(std::array::from_fn(|l| Real::max(self.0[l], o.0[l])))
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        Pack(std::array::from_fn(|l| f64::mul_add(self.0[l], a.0[l], b.0[l])))
    }
}

impl<const L: usize> Lane<L> for Pack<L> {
    #[inline(always)]
    fn load(a: &[f64; L]) -> Self {
        Pack(*a)
    }
    #[inline(always)]
    fn store(self, a: &mut [f64; L]) {
        *a = self.0;
    }
    #[inline(always)]
    fn at_least(self, t: Self) -> u32 {
        let mut bits = 0;
        for l in 0..L {
            bits |= ((self.0[l] >= t.0[l]) as u32) << l;
        }
        bits
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx::Avx4;

/// Whether this CPU has AVX2 and FMA, which [`Avx4`] and the loops compiled
/// for it need.
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn avx2_fma() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

/// Run `f` compiled with AVX2 and FMA, so that the portable arithmetic's
/// fused multiply-adds in it are single instructions rather than calls.
///
/// # Safety
/// The CPU must support AVX2 and FMA ([`avx2_fma`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn with_fma<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{Lane, Real};
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Sub};

    /// Four numbers in one AVX2 register.
    ///
    /// Its operations are safe functions around AVX and FMA intrinsics. A
    /// value of this type is only ever made inside code that runs after the
    /// CPU was found to support both ([`super::avx2_fma`], the run-time
    /// dispatch in `kernel` and `dynamics`), and the type is private to the
    /// crate, so no operation runs on a CPU without them. Every method is
    /// `inline(always)` so that it is compiled into its AVX2-enabled caller.
    #[derive(Clone, Copy)]
    pub(crate) struct Avx4(__m256d);

    macro_rules! avx_op {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for Avx4 {
                type Output = Avx4;
                #[inline(always)]
                fn $f(self, o: Avx4) -> Avx4 {
                    // SAFETY: see the type's documentation.
                    Avx4(unsafe { $intr(self.0, o.0) })
                }
            }
        };
    }
    avx_op!(Add, add, _mm256_add_pd);
    avx_op!(Sub, sub, _mm256_sub_pd);
    avx_op!(Mul, mul, _mm256_mul_pd);
    avx_op!(Div, div, _mm256_div_pd);

    impl Real for Avx4 {
        #[inline(always)]
        fn splat(v: f64) -> Avx4 {
            // SAFETY: see the type's documentation.
            Avx4(unsafe { _mm256_set1_pd(v) })
        }
        #[inline(always)]
        fn sqrt(self) -> Avx4 {
            // SAFETY: see the type's documentation.
            Avx4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn positive_part(self) -> Avx4 {
            // `max(a, 0)` returns 0 unless `a > 0`, as `f64::positive_part`.
            // SAFETY: see the type's documentation.
            Avx4(unsafe { _mm256_max_pd(self.0, _mm256_setzero_pd()) })
        }
        #[inline(always)]
        fn above(self, t: Avx4, a: Avx4) -> Avx4 {
            // SAFETY: see the type's documentation.
            Avx4(unsafe { _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(self.0, t.0), a.0) })
        }
        #[inline(always)]
        fn below(self, t: Avx4, a: Avx4) -> Avx4 {
            // SAFETY: see the type's documentation.
            Avx4(unsafe { _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(self.0, t.0), a.0) })
        }
        #[inline(always)]
        fn max(self, o: Avx4) -> Avx4 {
            // `vmaxpd a, b` is `a > b ? a : b`, as `f64::max` above.
            // SAFETY: see the type's documentation.
            Avx4(unsafe { _mm256_max_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn mul_add(self, a: Avx4, b: Avx4) -> Avx4 {
            // SAFETY: see the type's documentation.
            Avx4(unsafe { _mm256_fmadd_pd(self.0, a.0, b.0) })
        }
    }

    impl Lane<4> for Avx4 {
        #[inline(always)]
        fn load(a: &[f64; 4]) -> Avx4 {
            // SAFETY: `a` is four readable f64; see the type's documentation.
            Avx4(unsafe { _mm256_loadu_pd(a.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, a: &mut [f64; 4]) {
            // SAFETY: `a` is four writable f64; see the type's documentation.
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn at_least(self, t: Avx4) -> u32 {
            // SAFETY: see the type's documentation.
            unsafe { _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(self.0, t.0)) as u32 }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_implementation_gives_the_same_bits() {
        let a = [0.3, -1.7, 2.5e-3, f64::NAN];
        let b = [1.1, 0.0, -2.5e-3, 4.0];
        let t = Pack([0.5, -0.5, 0.0, 1.0]);
        let (p, q) = (Pack(a), Pack(b));
        let results =
            [p + q, p - q, p * q, p / q, p.sqrt(), p.positive_part(), p.above(t, q), p.below(t, q), p.mul_add(q, t)];
        for l in 0..4 {
            let s = (a[l], b[l]);
            let scalar = [
                s.0 + s.1,
                s.0 - s.1,
                s.0 * s.1,
                s.0 / s.1,
                s.0.sqrt(),
                s.0.positive_part(),
                s.0.above(t.0[l], s.1),
                s.0.below(t.0[l], s.1),
                s.0.mul_add(s.1, t.0[l]),
            ];
            for (r, e) in results.iter().zip(scalar) {
                assert_eq!(r.0[l].to_bits(), e.to_bits());
            }
        }
        assert_eq!(p.at_least(t), 0b0100);
        // The fused multiply-add rounds once: 0.3 * 1.1 + 0.5 is 0.83, where
        // a product then a sum gives the next number up.
        assert_eq!(p.mul_add(q, t).0[0], 0.83);
        assert_ne!((p * q + t).0[0], 0.83);
        #[cfg(target_arch = "x86_64")]
        if avx2_fma() {
            let (u, v, w) = (Avx4::load(&a), Avx4::load(&b), Avx4::load(&t.0));
            let vector = [
                u + v,
                u - v,
                u * v,
                u / v,
                u.sqrt(),
                u.positive_part(),
                u.above(w, v),
                u.below(w, v),
                u.mul_add(v, w),
            ];
            for (r, e) in vector.iter().zip(results) {
                let mut out = [0.0; 4];
                r.store(&mut out);
                assert_eq!(out.map(f64::to_bits), e.0.map(f64::to_bits));
            }
            assert_eq!(u.at_least(w), 0b0100);
        }
    }
}
