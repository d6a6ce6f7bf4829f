//! Fast, branch-free `tanh` used by every forward pass (training and real time alike).
//!
//! `f32::tanh` calls libm per element (tens of ns each), which would dominate a 16-128-128-16
//! forward pass. This version is written so the compiler vectorises it: `exp` by range reduction
//! (`2^k * p(r)`, `|r| <= ln2/2`, degree-6 Taylor polynomial) and `tanh(x) = (1-e)/(1+e)` with
//! `e = exp(-2|x|)`, one formula over the whole range (near 0 its error is absolute, about
//! 1e-7, like everywhere else). Maximum absolute error against `f64::tanh` is below 3e-7
//! (tested), i.e. about f32 precision. With FMA (AVX2 machines) the polynomial's
//! multiply-adds are fused; the results differ from the plain instance in the last bits only.
//! Training and inference use the same function, so both see exactly the same network.

/// Inputs beyond this magnitude give `tanh = ±1` in f32 (tanh(9) = 1 - 3e-8).
const TANH_SATURATION: f32 = 9.0;

/// `a * b + c`, fused when `FMA` (only instantiated so inside FMA-enabled functions; the
/// network's kernels use it too).
#[inline(always)]
pub(crate) fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// `exp(y)` for `y` in `[-18, 0]`, branch-free; relative error below 2.5e-7.
#[inline(always)]
fn exp_nonpositive<const FMA: bool>(y: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // Round to nearest with the 1.5 * 2^23 trick (vectorises without SSE4.1 `round`).
    const ROUND_MAGIC: f32 = 12_582_912.0;
    let kf = (y * LOG2E + ROUND_MAGIC) - ROUND_MAGIC;
    let r = madd::<FMA>(-kf, LN2_LO, madd::<FMA>(-kf, LN2_HI, y));
    // Taylor polynomial of exp(r) to degree 6 (truncation below 1.2e-7 relative), Horner.
    let mut p = 1.0 / 720.0;
    for c in [1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
        p = madd::<FMA>(p, r, c);
    }
    // 2^k for integral k in [-27, 0] straight into the exponent bits. `kf + 127 + 2^23` is an
    // exact float whose low mantissa bits are the biased exponent k + 127; reading them this
    // way (instead of a saturating `as i32` cast) keeps the loop vectorisable.
    const EXP_BIAS_MAGIC: f32 = 8_388_608.0 + 127.0;
    let biased = (kf + EXP_BIAS_MAGIC).to_bits() - 0x4B00_0000;
    let two_k = f32::from_bits(biased << 23);
    p * two_k
}

/// [`tanh_fast`], with fused multiply-adds when `FMA` (call that instance only from code
/// compiled with the `fma` target feature, as the network's kernels are).
#[inline(always)]
pub(crate) fn tanh_with<const FMA: bool>(x: f32) -> f32 {
    let ax = x.abs().min(TANH_SATURATION);
    let e = exp_nonpositive::<FMA>(-2.0 * ax);
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

/// Hyperbolic tangent, accurate to ~3e-7 absolute, vectorisable (see module docs).
#[inline(always)]
pub fn tanh_fast(x: f32) -> f32 {
    tanh_with::<false>(x)
}

#[inline(always)]
fn tanh_slice_generic<const FMA: bool>(values: &mut [f32]) {
    for v in values.iter_mut() {
        *v = tanh_with::<FMA>(*v);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn tanh_slice_avx2(values: &mut [f32]) {
    tanh_slice_generic::<true>(values);
}

/// Applies the tanh of this module to every element in place, using AVX2 and FMA when the
/// CPU has them (runtime detection; no compile-time CPU flags are needed).
pub fn tanh_in_place(values: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the required CPU features were detected just above.
            unsafe { tanh_slice_avx2(values) };
            return;
        }
    }
    tanh_slice_generic::<false>(values);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_fast_matches_f64_tanh() {
        let mut max_err = 0.0f64;
        let mut worst = 0.0f32;
        let n = 400_001;
        for i in 0..n {
            let x = -20.0 + 40.0 * (i as f32) / ((n - 1) as f32);
            for &xv in &[x, x * 1e-3, x * 1e-6] {
                let err = (f64::from(tanh_fast(xv)) - f64::from(xv).tanh()).abs();
                if err > max_err {
                    max_err = err;
                    worst = xv;
                }
            }
        }
        assert!(max_err < 3e-7, "max error {max_err} at x = {worst}");
        eprintln!("tanh_fast max error {max_err:e} at x = {worst}");
        assert_eq!(tanh_fast(0.0), 0.0);
        assert_eq!(tanh_fast(50.0), 1.0);
        assert_eq!(tanh_fast(-50.0), -1.0);
        assert_eq!(tanh_fast(-0.7), -tanh_fast(0.7));
    }

    #[test]
    fn fused_instance_matches_f64_tanh() {
        #[cfg(target_arch = "x86_64")]
        {
            if !(std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma"))
            {
                return;
            }
            let mut v: Vec<f32> = (0..400_001)
                .map(|i| -20.0 + 40.0 * i as f32 / 400_000.0)
                .collect();
            v.extend([1e-7f32, -3e-4, 0.0, -0.0]);
            let mut t = v.clone();
            tanh_in_place(&mut t);
            let worst = v
                .iter()
                .zip(&t)
                .map(|(&x, &y)| (f64::from(y) - f64::from(x).tanh()).abs())
                .fold(0.0f64, f64::max);
            assert!(worst < 3e-7, "max error {worst}");
        }
    }

    #[test]
    fn slice_version_equals_scalar() {
        let mut v: Vec<f32> = (0..1000).map(|i| (i as f32 - 500.0) * 0.013).collect();
        let expected: Vec<f32> = v.iter().map(|&x| tanh_fast(x)).collect();
        tanh_in_place(&mut v);
        for (a, b) in v.iter().zip(&expected) {
            assert!((a - b).abs() <= 1e-7, "{a} vs {b}");
        }
    }
}
