//! One function compiled twice, for the baseline x86-64 and for AVX2, the
//! processor's choice made at run time (std's cached CPUID test).
//!
//! Rust never contracts a multiply and an add into a fused one on its own, and
//! LLVM does not reorder floating-point arithmetic without leave, so the two
//! compilations carry out the same IEEE operations in the same order and give
//! the same bits; the AVX2 one does it in three-operand instructions, without
//! the register copies the baseline's two-operand SSE2 needs, and with wider
//! vectors where LLVM finds them (docs/performance.md, issue 32's seventh
//! round). What the body calls is compiled twice only where it is inlined into
//! it, so its callees on the hot path are `#[inline(always)]`.

/// Defines `NAME`, which runs `BASELINE` (an `#[inline(always)]` function of
/// the same signature, written by the caller) compiled for AVX2 where the
/// processor has it (through `AVX2`, also defined here) and as compiled for
/// the baseline elsewhere:
///
/// ```
/// struct Gain(f64);
/// impl Gain {
///     skein_math::avx2_or_baseline! {
///         /// The gain times `x`.
///         pub fn apply(&self, x: f64) -> f64 => apply_avx2, apply_baseline
///     }
///     #[inline(always)]
///     fn apply_baseline(&self, x: f64) -> f64 {
///         self.0 * x
///     }
/// }
/// assert_eq!(Gain(2.0).apply(1.5), 3.0);
/// ```
///
/// A free function takes the same form without `&self`.
#[macro_export]
macro_rules! avx2_or_baseline {
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident(&self $(, $arg:ident : $ty:ty)* $(,)?) -> $ret:ty
            => $avx2:ident, $baseline:ident
    ) => {
        $(#[$meta])*
        $vis fn $name(&self $(, $arg: $ty)*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            if ::std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the processor has AVX2, checked just above.
                return unsafe { self.$avx2($($arg),*) };
            }
            self.$baseline($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(dead_code)]
        unsafe fn $avx2(&self $(, $arg: $ty)*) -> $ret {
            self.$baseline($($arg),*)
        }
    };
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) -> $ret:ty
            => $avx2:ident, $baseline:ident
    ) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            if ::std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the processor has AVX2, checked just above.
                return unsafe { $avx2($($arg),*) };
            }
            $baseline($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(dead_code)]
        unsafe fn $avx2($($arg: $ty),*) -> $ret {
            $baseline($($arg),*)
        }
    };
}

#[cfg(test)]
mod tests {
    /// Both compilations of a body whose rounding shows (a sum in a fixed
    /// order, products not fused) give the same bits.
    #[inline(always)]
    fn sum_baseline(xs: &[f64], w: &[f64]) -> f64 {
        let mut s = 0.0;
        for (x, w) in xs.iter().zip(w) {
            s += x * w;
        }
        s
    }

    crate::avx2_or_baseline! {
        fn sum(xs: &[f64], w: &[f64]) -> f64 => sum_avx2, sum_baseline
    }

    #[test]
    fn both_compilations_give_the_same_bits() {
        let xs: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.37).sin() * 1e3).collect();
        let w: Vec<f64> = (0..1000).map(|k| (k as f64 * 1.13).cos() / 7.0).collect();
        let baseline = sum_baseline(&xs, &w);
        assert_eq!(sum(&xs, &w).to_bits(), baseline.to_bits());
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, checked just above.
            let avx2 = unsafe { sum_avx2(&xs, &w) };
            assert_eq!(avx2.to_bits(), baseline.to_bits());
        }
    }
}
