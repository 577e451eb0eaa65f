//! Numbers that are one run (`f64`) or several runs side by side in SIMD
//! lanes ([`F64x8`]). The model's right-hand side and the integrator are
//! written once, generic over [`Lanes`]; each lane does exactly the
//! operations a scalar run does, so a run's figures are the same bit for bit
//! whether it ran alone or beside seven others.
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

/// Eight f64 lanes; one AVX-512 register, two AVX2 registers.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(64))]
pub struct F64x8(pub [f64; 8]);

macro_rules! lanewise_binop {
    ($ty:ident, $zero:expr, $trait:ident, $method:ident, $op:tt) => {
        impl $trait for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $method(self, rhs: $ty) -> $ty {
                let mut out = [$zero; 8];
                for i in 0..8 {
                    out[i] = self.0[i] $op rhs.0[i];
                }
                $ty(out)
            }
        }
    };
}

macro_rules! lanewise_unop {
    ($ty:ident, $zero:expr, $trait:ident, $method:ident, $op:tt) => {
        #[allow(clippy::needless_range_loop)]
        impl $trait for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $method(self) -> $ty {
                let mut out = [$zero; 8];
                for i in 0..8 {
                    out[i] = $op self.0[i];
                }
                $ty(out)
            }
        }
    };
}

/// A lane-wise comparison of two `F64x8`, as a method of `Lanes`.
macro_rules! lanewise_cmp {
    ($method:ident, $op:tt) => {
        #[inline(always)]
        fn $method(self, other: Self) -> Mask8 {
            let mut m = [0; 8];
            for i in 0..8 {
                m[i] = if self.0[i] $op other.0[i] { !0 } else { 0 };
            }
            Mask8(m)
        }
    };
}

lanewise_binop!(F64x8, 0.0, Add, add, +);
lanewise_binop!(F64x8, 0.0, Sub, sub, -);
lanewise_binop!(F64x8, 0.0, Mul, mul, *);
lanewise_binop!(F64x8, 0.0, Div, div, /);

lanewise_unop!(F64x8, 0.0, Neg, neg, -);

// Fixed 8-lane loops over parallel arrays: indexing is clearer than zips,
// and LLVM unrolls and vectorises them either way.
#[allow(clippy::needless_range_loop)]
impl F64x8 {
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut out = [0.0; 8];
        for i in 0..8 {
            out[i] = f(self.0[i]);
        }
        F64x8(out)
    }

    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut out = [0.0; 8];
        for i in 0..8 {
            out[i] = f(self.0[i], other.0[i]);
        }
        F64x8(out)
    }
}

#[allow(clippy::needless_range_loop)]
impl Lanes for F64x8 {
    const WIDTH: usize = 8;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        F64x8([x; 8])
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
        let mut out = [0.0; 8];
        for i in 0..8 {
            out[i] = if self.0[i] < other.0[i] {
                if_less.0[i]
            } else {
                otherwise.0[i]
            };
        }
        F64x8(out)
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        let mut out = [0.0; 8];
        for i in 0..8 {
            out[i] = f64::mul_add(self.0[i], a.0[i], b.0[i]);
        }
        F64x8(out)
    }
    type Mask = Mask8;
    lanewise_cmp!(lt, <);
    lanewise_cmp!(le, <=);
    #[inline(always)]
    fn select(mask: Mask8, if_true: Self, if_false: Self) -> Self {
        let mut out = [0.0; 8];
        for i in 0..8 {
            out[i] = if mask.0[i] != 0 {
                if_true.0[i]
            } else {
                if_false.0[i]
            };
        }
        F64x8(out)
    }
    #[inline(always)]
    fn bits(mask: Mask8) -> u32 {
        let mut bits = 0;
        for i in 0..8 {
            bits |= u32::from(mask.0[i] != 0) << i;
        }
        bits
    }
}

/// Eight lanes' truth values, all bits set where true: lane-wise logic on
/// them is whole-register logic, which a bit per lane packed in a byte
/// was not (LLVM unpacked and repacked the byte at every step).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(64))]
pub struct Mask8(pub [u64; 8]);

lanewise_binop!(Mask8, 0, BitAnd, bitand, &);
lanewise_binop!(Mask8, 0, BitOr, bitor, |);

lanewise_unop!(Mask8, 0, Not, not, !);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_match_scalar_ops() {
        let a = F64x8([1.0, -2.0, 3.5, 0.0, 1e-300, -7.0, 2.0, 9.0]);
        let b = F64x8([3.0, 4.0, -0.5, 2.0, 1e10, 7.0, 2.0, -1.0]);
        let c = (a * b + a) / b - a.abs().sqrt().max(b.min(a));
        for i in 0..8 {
            let (x, y) = (a.0[i], b.0[i]);
            let want = (x * y + x) / y - x.abs().sqrt().max(y.min(x));
            assert_eq!(c.lane(i).to_bits(), want.to_bits());
        }
    }

    #[test]
    fn masks_match_scalar_comparisons() {
        let a = F64x8([1.0, f64::NAN, 3.0, -0.0, 2.0, 5.0, f64::INFINITY, -1.0]);
        let b = F64x8([1.0, 0.0, 2.0, 0.0, f64::NAN, 6.0, f64::INFINITY, -2.0]);
        let (lt, le) = (a.lt(b), a.le(b));
        let picked = F64x8::select(lt | !le, a, b);
        for i in 0..8 {
            let (x, y) = (a.0[i], b.0[i]);
            assert_eq!(F64x8::bits(lt) >> i & 1 == 1, x < y, "lane {i}");
            assert_eq!(F64x8::bits(le) >> i & 1 == 1, x <= y, "lane {i}");
            let le = x <= y;
            let want = <f64 as Lanes>::select(x < y || !le, x, y);
            assert_eq!(picked.0[i].to_bits(), want.to_bits(), "lane {i}");
        }
        let fused = a.mul_add(b, a);
        for i in 0..8 {
            let want = a.0[i].mul_add(b.0[i], a.0[i]);
            assert_eq!(fused.0[i].to_bits(), want.to_bits(), "lane {i}");
        }
    }
}
