//! Numbers that are one run (`f64`) or several runs side by side in SIMD
//! lanes ([`F64x8`]). The model's right-hand side and the integrator are
//! written once, generic over [`Lanes`]; each lane does exactly the
//! operations a scalar run does, so a run's figures are the same bit for bit
//! whether it ran alone or beside seven others.
//!
//! Only IEEE add, sub, mul, div, sqrt, abs, min and max are used (no fused
//! multiply-add), so scalar and vector code round identically.

use std::ops::{Add, Div, Mul, Neg, Sub};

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
}

/// Eight f64 lanes; one AVX-512 register, two AVX2 registers.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(64))]
pub struct F64x8(pub [f64; 8]);

macro_rules! lanewise_binop {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for F64x8 {
            type Output = F64x8;
            #[inline(always)]
            fn $method(self, rhs: F64x8) -> F64x8 {
                let mut out = [0.0; 8];
                for i in 0..8 {
                    out[i] = self.0[i] $op rhs.0[i];
                }
                F64x8(out)
            }
        }
    };
}

lanewise_binop!(Add, add, +);
lanewise_binop!(Sub, sub, -);
lanewise_binop!(Mul, mul, *);
lanewise_binop!(Div, div, /);

// Fixed 8-lane loops over parallel arrays: indexing is clearer than zips,
// and LLVM unrolls and vectorises them either way.
#[allow(clippy::needless_range_loop)]
impl Neg for F64x8 {
    type Output = F64x8;
    #[inline(always)]
    fn neg(self) -> F64x8 {
        let mut out = [0.0; 8];
        for i in 0..8 {
            out[i] = -self.0[i];
        }
        F64x8(out)
    }
}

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
}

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
}
