//! Numbers that are one run (`f64`) or several runs side by side in SIMD
//! lanes ([`F64x8`], one AVX-512 register; [`F64x4`], one AVX2 register).
//! The model's right-hand side and the integrator are written once, generic
//! over [`Lanes`]; each lane does exactly the operations a scalar run does,
//! so a run's figures are the same bit for bit whether it ran alone or
//! beside others, at any width.
//!
//! Only IEEE add, sub, mul, div, sqrt, abs, min, max and fused multiply-add
//! are used. A fused multiply-add is written out ([`Lanes::mul_add`]), never
//! left to the compiler, and rounds once in scalar code (`f64::mul_add`) as
//! in vector code, so both round identically.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// A lane-wise number: `WIDTH` independent f64 values.
pub trait Lanes:
    Copy
    + Default
    + Send
    + Sync
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + 'static
{
    /// Number of lanes.
    const WIDTH: usize;
    /// Every lane set to `x`.
    fn splat(x: f64) -> Self;
    /// Lane-wise absolute value.
    fn abs(self) -> Self;
    /// Lane-wise square root.
    fn sqrt(self) -> Self;
    /// Lane-wise maximum (as `f64::max`).
    fn max(self, other: Self) -> Self;
    /// Lane-wise minimum (as `f64::min`).
    fn min(self, other: Self) -> Self;
    /// One lane.
    fn lane(&self, i: usize) -> f64;
    /// Set one lane.
    fn set_lane(&mut self, i: usize, x: f64);
    /// Lane-wise `if self < other { if_less } else { otherwise }`.
    fn select_lt(self, other: Self, if_less: Self, otherwise: Self) -> Self;
    /// Lane-wise fused `self * a + b`, rounded once.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// One truth value per lane.
    type Mask: Copy
        + BitAnd<Output = Self::Mask>
        + BitOr<Output = Self::Mask>
        + Not<Output = Self::Mask>;
    /// Lane-wise `self < other`: false where either is NaN.
    fn lt(self, other: Self) -> Self::Mask;
    /// Lane-wise `self <= other`: false where either is NaN.
    fn le(self, other: Self) -> Self::Mask;
    /// Lane-wise `if mask { if_true } else { if_false }`.
    fn select(mask: Self::Mask, if_true: Self, if_false: Self) -> Self;
    /// Bit `i` set where lane `i` of `mask` is true.
    fn bits(mask: Self::Mask) -> u32;
    /// Whether every lane of `mask` is true.
    #[inline(always)]
    fn all(mask: Self::Mask) -> bool {
        Self::bits(mask) == (1 << Self::WIDTH) - 1
    }
}

/// Nothing, but LLVM's loop vectorizer cannot see through it: a loop over
/// the state's components that calls it stays a loop of lane vectors.
/// With eight components (a power of two) the vectorizer would otherwise
/// run such a loop four components at a time, transposing every lane
/// vector to do so (`vunpcklpd`, `vperm2f128`): the integration loop of W1
/// took 123 M instructions instead of 91 M when the Rodas5P stages' sums
/// were vectorized that way. Only the machine code depends on it.
#[inline(always)]
pub fn keep_loop_scalar() {
    // SAFETY: an empty instruction sequence that touches no memory, stack
    // or flags.
    #[cfg(any(target_arch = "x86_64", target_arch = "x86", target_arch = "aarch64"))]
    unsafe {
        std::arch::asm!("", options(nomem, nostack, preserves_flags))
    }
}

/// `*dst = *src`, in two halves: LLVM copies a block of up to eight
/// vector registers with inline moves and a larger one by calling memcpy,
/// and the state arrays of a lane group (eight registers on AVX2, at that
/// limit) are copied at every pass of the integration loop.
#[inline(always)]
pub fn copy_in_halves<T: Copy, const N: usize>(dst: &mut [T; N], src: &[T; N]) {
    let (dst_low, dst_high) = dst.split_at_mut(N / 2);
    let (src_low, src_high) = src.split_at(N / 2);
    dst_low.copy_from_slice(src_low);
    dst_high.copy_from_slice(src_high);
}

impl Lanes for f64 {
    const WIDTH: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        f64::min(self, other)
    }
    #[inline(always)]
    fn lane(&self, _i: usize) -> f64 {
        *self
    }
    #[inline(always)]
    fn set_lane(&mut self, _i: usize, x: f64) {
        *self = x;
    }
    #[inline(always)]
    fn select_lt(self, other: Self, if_less: Self, otherwise: Self) -> Self {
        if self < other { if_less } else { otherwise }
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        f64::mul_add(self, a, b)
    }
    type Mask = bool;
    #[inline(always)]
    fn lt(self, other: Self) -> bool {
        self < other
    }
    #[inline(always)]
    fn le(self, other: Self) -> bool {
        self <= other
    }
    #[inline(always)]
    fn select(mask: bool, if_true: Self, if_false: Self) -> Self {
        if mask { if_true } else { if_false }
    }
    #[inline(always)]
    fn bits(mask: bool) -> u32 {
        u32::from(mask)
    }
}

macro_rules! lanewise_binop {
    ($ty:ident, $n:literal, $zero:expr, $trait:ident, $method:ident, $op:tt) => {
        impl $trait for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $method(self, rhs: $ty) -> $ty {
                let mut out = [$zero; $n];
                for i in 0..$n {
                    out[i] = self.0[i] $op rhs.0[i];
                }
                $ty(out)
            }
        }
    };
}

macro_rules! lanewise_unop {
    ($ty:ident, $n:literal, $zero:expr, $trait:ident, $method:ident, $op:tt) => {
        #[allow(clippy::needless_range_loop)]
        impl $trait for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $method(self) -> $ty {
                let mut out = [$zero; $n];
                for i in 0..$n {
                    out[i] = $op self.0[i];
                }
                $ty(out)
            }
        }
    };
}

/// A lane-wise comparison, as a method of `Lanes`.
macro_rules! lanewise_cmp {
    ($mask:ident, $n:literal, $method:ident, $op:tt) => {
        #[inline(always)]
        fn $method(self, other: Self) -> $mask {
            let mut m = [0; $n];
            for i in 0..$n {
                m[i] = if self.0[i] $op other.0[i] { !0 } else { 0 };
            }
            $mask(m)
        }
    };
}

/// A type of `$n` f64 lanes and its mask type, aligned to `$align` bytes.
macro_rules! lanes_type {
    ($(#[$doc:meta])* $ty:ident, $(#[$mask_doc:meta])* $mask:ident, $n:literal, $align:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        #[repr(C, align($align))]
        pub struct $ty(pub [f64; $n]);

        $(#[$mask_doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        #[repr(C, align($align))]
        pub struct $mask(pub [u64; $n]);

        lanewise_binop!($ty, $n, 0.0, Add, add, +);
        lanewise_binop!($ty, $n, 0.0, Sub, sub, -);
        lanewise_binop!($ty, $n, 0.0, Mul, mul, *);
        lanewise_binop!($ty, $n, 0.0, Div, div, /);
        lanewise_unop!($ty, $n, 0.0, Neg, neg, -);
        lanewise_binop!($mask, $n, 0, BitAnd, bitand, &);
        lanewise_binop!($mask, $n, 0, BitOr, bitor, |);
        lanewise_unop!($mask, $n, 0, Not, not, !);

        // Fixed loops over parallel arrays: indexing is clearer than zips,
        // and LLVM unrolls and vectorises them either way.
        #[allow(clippy::needless_range_loop)]
        impl $ty {
            #[inline(always)]
            fn map(self, f: impl Fn(f64) -> f64) -> Self {
                let mut out = [0.0; $n];
                for i in 0..$n {
                    out[i] = f(self.0[i]);
                }
                $ty(out)
            }

            #[inline(always)]
            fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
                let mut out = [0.0; $n];
                for i in 0..$n {
                    out[i] = f(self.0[i], other.0[i]);
                }
                $ty(out)
            }
        }

        #[allow(clippy::needless_range_loop)]
        impl Lanes for $ty {
            const WIDTH: usize = $n;
            #[inline(always)]
            fn splat(x: f64) -> Self {
                $ty([x; $n])
            }
            #[inline(always)]
            fn abs(self) -> Self {
                self.map(f64::abs)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                self.map(f64::sqrt)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                self.zip(other, f64::max)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                self.zip(other, f64::min)
            }
            #[inline(always)]
            fn lane(&self, i: usize) -> f64 {
                self.0[i]
            }
            #[inline(always)]
            fn set_lane(&mut self, i: usize, x: f64) {
                self.0[i] = x;
            }
            #[inline(always)]
            fn select_lt(self, other: Self, if_less: Self, otherwise: Self) -> Self {
                let mut out = [0.0; $n];
                for i in 0..$n {
                    out[i] = if self.0[i] < other.0[i] {
                        if_less.0[i]
                    } else {
                        otherwise.0[i]
                    };
                }
                $ty(out)
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                let mut out = [0.0; $n];
                for i in 0..$n {
                    out[i] = f64::mul_add(self.0[i], a.0[i], b.0[i]);
                }
                $ty(out)
            }
            type Mask = $mask;
            lanewise_cmp!($mask, $n, lt, <);
            lanewise_cmp!($mask, $n, le, <=);
            #[inline(always)]
            fn select(mask: $mask, if_true: Self, if_false: Self) -> Self {
                let mut out = [0.0; $n];
                for i in 0..$n {
                    out[i] = if mask.0[i] != 0 {
                        if_true.0[i]
                    } else {
                        if_false.0[i]
                    };
                }
                $ty(out)
            }
            #[inline(always)]
            fn bits(mask: $mask) -> u32 {
                let mut bits = 0;
                for i in 0..$n {
                    bits |= u32::from(mask.0[i] != 0) << i;
                }
                bits
            }
        }
    };
}

lanes_type!(
    /// Eight f64 lanes: one AVX-512 register.
    F64x8,
    /// Eight lanes' truth values, all bits set where true: lane-wise logic on
    /// them is whole-register logic, which a bit per lane packed in a byte
    /// was not (LLVM unpacked and repacked the byte at every step).
    Mask8,
    8,
    64
);

lanes_type!(
    /// Four f64 lanes: one AVX2 register.
    F64x4,
    /// Four lanes' truth values, as [`Mask8`]'s.
    Mask4,
    4,
    32
);

#[cfg(test)]
mod tests {
    use super::*;

    fn lanes<L: Lanes>(x: &[f64]) -> L {
        let mut v = L::splat(0.0);
        for (i, &x) in x.iter().take(L::WIDTH).enumerate() {
            v.set_lane(i, x);
        }
        v
    }

    fn ops_match_scalar_ops<L: Lanes>() {
        let xs = [1.0, -2.0, 3.5, 0.0, 1e-300, -7.0, 2.0, 9.0];
        let ys = [3.0, 4.0, -0.5, 2.0, 1e10, 7.0, 2.0, -1.0];
        let (a, b) = (lanes::<L>(&xs), lanes::<L>(&ys));
        let c = (a * b + a) / b - a.abs().sqrt().max(b.min(a));
        let fused = a.mul_add(b, -a);
        for i in 0..L::WIDTH {
            let (x, y) = (xs[i], ys[i]);
            let want = (x * y + x) / y - x.abs().sqrt().max(y.min(x));
            assert_eq!(c.lane(i).to_bits(), want.to_bits(), "lane {i}");
            assert_eq!(fused.lane(i).to_bits(), x.mul_add(y, -x).to_bits());
        }
    }

    fn masks_match_scalar_comparisons<L: Lanes>() {
        let xs = [1.0, f64::NAN, 3.0, -0.0, 2.0, 5.0, f64::INFINITY, -1.0];
        let ys = [1.0, 0.0, 2.0, 0.0, f64::NAN, 6.0, f64::INFINITY, -2.0];
        // Every pair, whatever the width.
        for shift in (0..xs.len()).step_by(L::WIDTH) {
            let (a, b) = (lanes::<L>(&xs[shift..]), lanes::<L>(&ys[shift..]));
            let (lt, le) = (a.lt(b), a.le(b));
            let picked = L::select(lt | !le, a, b);
            let below = a.select_lt(b, a, b);
            for i in 0..L::WIDTH {
                let (x, y) = (xs[shift + i], ys[shift + i]);
                assert_eq!(L::bits(lt) >> i & 1 == 1, x < y, "lane {i}");
                assert_eq!(L::bits(le) >> i & 1 == 1, x <= y, "lane {i}");
                let unordered_or_above =
                    matches!(x.partial_cmp(&y), Some(std::cmp::Ordering::Greater) | None);
                let want = if x < y || unordered_or_above { x } else { y };
                assert_eq!(picked.lane(i).to_bits(), want.to_bits(), "lane {i}");
                let want = if x < y { x } else { y };
                assert_eq!(below.lane(i).to_bits(), want.to_bits(), "lane {i}");
            }
            let every = (0..L::WIDTH).all(|i| xs[shift + i] < ys[shift + i]);
            assert_eq!(L::all(lt), every);
        }
        // All true, and all true but one lane.
        let (zero, one) = (L::splat(0.0), L::splat(1.0));
        assert!(L::all(zero.lt(one)));
        for i in 0..L::WIDTH {
            let mut b = one;
            b.set_lane(i, 0.0);
            assert!(!L::all(zero.lt(b)), "lane {i}");
        }
    }

    #[test]
    fn copies_in_halves_copy_every_element() {
        let src: [F64x4; 9] = std::array::from_fn(|k| F64x4([k as f64, -1.0, 2.5, k as f64 * 3.0]));
        let mut dst = [F64x4::splat(f64::NAN); 9];
        copy_in_halves(&mut dst, &src);
        assert_eq!(dst, src);
        let mut one = [7u8];
        copy_in_halves(&mut one, &[9]);
        assert_eq!(one, [9]);
    }

    #[test]
    fn eight_lanes_match_scalar_ops() {
        ops_match_scalar_ops::<F64x8>();
        masks_match_scalar_comparisons::<F64x8>();
    }

    #[test]
    fn four_lanes_match_scalar_ops() {
        ops_match_scalar_ops::<F64x4>();
        masks_match_scalar_comparisons::<F64x4>();
    }
}
