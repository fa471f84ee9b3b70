//! Exact sums: fixed-point accumulation of f64 terms, so that a sum does not depend on the
//! order its terms arrive in (the sufficient statistics of [`crate::Information`] are the
//! same bits whether samples come in one batch or many, in any order, on any vehicle).
//!
//! A term t is rounded to a multiple of 2⁻⁶⁰ (two limbs: ⌊t·2²⁰⌉ and the remainder's
//! ⌊·2⁴⁰⌉, each formed by the 1.5·2⁵² trick, which rounds in plain SSE2/AVX2 arithmetic and
//! vectorises) and added as integers. The rounding is absolute, 2⁻⁶¹ at most, far below an
//! f64's own rounding of every term this crate adds (|t| ≳ 1e-3); the sum is exact. Terms
//! must satisfy |t| < 2³¹ ([`MAX_TERM`]); totals up to 2⁶⁷ fit an i128.

/// Terms must be smaller than this in magnitude (the callers bound the noise variance so
/// that no term reaches it).
pub(crate) const MAX_TERM: f64 = (1u64 << 31) as f64;

const HI_SCALE: f64 = (1u64 << 20) as f64;
const LO_SCALE: f64 = (1u64 << 40) as f64;
/// Adding 1.5·2⁵² to |x| < 2⁵¹ leaves round(x) in the low mantissa bits.
const MAGIC: f64 = 6_755_399_441_055_744.0;
/// Terms per limb before the limbs are folded into the i128 totals: |hi| < 2⁵¹ and
/// |lo| ≤ 2³⁹, so 2¹¹ of them cannot overflow an i64.
const FLUSH_EVERY: u32 = 1 << 11;

/// One fixed-point unit, 2⁻⁶⁰.
pub(crate) const UNIT: f64 = 1.0 / (1u128 << 60) as f64;

#[inline(always)]
fn round_bits(x: f64) -> (i64, f64) {
    let y = x + MAGIC;
    ((y.to_bits() as i64).wrapping_sub(MAGIC.to_bits() as i64), y - MAGIC)
}

/// t·2⁶⁰ as two limbs (hi·2⁴⁰ + lo).
#[inline(always)]
fn split(t: f64) -> (i64, i64) {
    let x = t * HI_SCALE;
    let (hi, h) = round_bits(x);
    let (lo, _) = round_bits((x - h) * LO_SCALE);
    (hi, lo)
}

/// A fixed-point total back to the nearest f64.
#[inline]
pub(crate) fn to_f64(v: i128) -> f64 {
    // By magnitude, in two halves: a negative value's low half as unsigned would cancel.
    let a = v.unsigned_abs();
    let x = ((a >> 64) as u64 as f64 * (2.0f64).powi(64) + (a as u64) as f64) * UNIT;
    if v < 0 { -x } else { x }
}

/// One f64 as a fixed-point value.
#[inline]
pub(crate) fn from_f64(t: f64) -> i128 {
    let (hi, lo) = split(t);
    ((hi as i128) << 40) + lo as i128
}

/// Fixed-point totals of `len` entries, with the i64 limbs that terms go to first.
pub(crate) struct Accumulator {
    total: Vec<i128>,
    hi: Vec<i64>,
    lo: Vec<i64>,
    pending: u32,
}

impl Accumulator {
    pub(crate) fn new(len: usize) -> Self {
        Self {
            total: vec![0; len],
            hi: vec![0; len],
            lo: vec![0; len],
            pending: 0,
        }
    }

    /// Adds `scale · xs[i]` to entry `offset + i` for every i. Each call is one term per
    /// entry; call [`Accumulator::step`] after each round of calls that touches an entry
    /// at most once.
    #[inline]
    pub(crate) fn add_scaled(&mut self, offset: usize, scale: f64, xs: &[f64]) {
        let hi = &mut self.hi[offset..offset + xs.len()];
        let lo = &mut self.lo[offset..offset + xs.len()];
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { add_scaled_avx2(hi, lo, scale, xs) };
            return;
        }
        add_scaled_body(hi, lo, scale, xs);
    }

    /// Marks the end of one term per entry (one sample), folding the limbs into the totals
    /// before they could overflow.
    #[inline]
    pub(crate) fn step(&mut self) {
        self.pending += 1;
        if self.pending == FLUSH_EVERY {
            self.flush();
        }
    }

    fn flush(&mut self) {
        for ((t, h), l) in self.total.iter_mut().zip(&mut self.hi).zip(&mut self.lo) {
            *t += ((*h as i128) << 40) + *l as i128;
            *h = 0;
            *l = 0;
        }
        self.pending = 0;
    }

    /// The exact totals.
    pub(crate) fn finish(mut self) -> Vec<i128> {
        self.flush();
        self.total
    }
}

/// The same IEEE operations lane by lane in either build, so the same bits.
#[inline(always)]
fn add_scaled_body(hi: &mut [i64], lo: &mut [i64], scale: f64, xs: &[f64]) {
    for ((h, l), &x) in hi.iter_mut().zip(lo.iter_mut()).zip(xs) {
        let (a, b) = split(scale * x);
        *h = h.wrapping_add(a);
        *l = l.wrapping_add(b);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn add_scaled_avx2(hi: &mut [i64], lo: &mut [i64], scale: f64, xs: &[f64]) {
    add_scaled_body(hi, lo, scale, xs);
}

/// Adds `b` into `a` entry by entry (exact, so in any order).
pub(crate) fn add_into(a: &mut [i128], b: &[i128]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += *y;
    }
}

/// a += b term by term for sums from outside (another vehicle's statistics), which no
/// check bounds: false, with `a` partly added, where a sum would overflow.
#[must_use]
pub(crate) fn checked_add_into(a: &mut [i128], b: &[i128]) -> bool {
    for (x, y) in a.iter_mut().zip(b) {
        match x.checked_add(*y) {
            Some(s) => *x = s,
            None => return false,
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fixed_point_sum_is_the_same_in_any_order_and_close_to_the_true_sum() {
        // Terms of very different sizes, whose f64 sum depends on the order.
        let terms: Vec<f64> = (0..5000)
            .map(|k| {
                let x = ((k as f64) * 0.618_033_988_75).fract() - 0.5;
                x * 10f64.powi(k % 9 - 3)
            })
            .collect();
        let sum = |order: &[f64]| {
            let mut acc = Accumulator::new(1);
            for &t in order {
                acc.add_scaled(0, t, &[1.0]);
                acc.step();
            }
            acc.finish()[0]
        };
        let forward = sum(&terms);
        let mut reversed = terms.clone();
        reversed.reverse();
        let mut shuffled = terms.clone();
        shuffled.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
        assert_eq!(forward, sum(&reversed));
        assert_eq!(forward, sum(&shuffled));
        let f64_forward: f64 = terms.iter().sum();
        let f64_reversed: f64 = reversed.iter().sum();
        assert_ne!(f64_forward, f64_reversed, "the terms do depend on the order in f64");
        // Against a sum in 128-bit integers of the terms' exact values at 2⁻⁶⁰.
        let exact: i128 = terms.iter().map(|&t| (t * (1u128 << 60) as f64).round() as i128).sum();
        assert!((forward - exact).abs() <= terms.len() as i128, "{forward} vs {exact}");
        assert!((to_f64(forward) - f64_forward).abs() < 1e-9 * f64_forward.abs().max(1.0));
    }

    #[test]
    fn the_limbs_round_trip_and_flushing_keeps_the_total() {
        for t in [0.0, 1.0, -1.0, 0.1, -3.7e-5, 1e9, -2.0e9, 123_456.789] {
            let back = to_f64(from_f64(t));
            assert!((back - t).abs() <= 2.0 * UNIT + t.abs() * 1e-16, "{t} → {back}");
        }
        // More terms than one flush holds.
        let mut acc = Accumulator::new(2);
        for _ in 0..3 * FLUSH_EVERY + 7 {
            acc.add_scaled(0, 1.0e9, &[1.0, -0.5]);
            acc.step();
        }
        let t = acc.finish();
        let n = (3 * FLUSH_EVERY + 7) as f64;
        assert_eq!(to_f64(t[0]), 1.0e9 * n);
        assert_eq!(to_f64(t[1]), -0.5e9 * n);
    }
}
