//! Angles on the circle.

use std::f64::consts::{PI, TAU};

/// Maps an angle in radians into (-pi, pi].
pub fn wrap(angle_rad: f64) -> f64 {
    // `angle_rad.rem_euclid(TAU)`, into [0, 2 pi), bit for bit, without calling `fmod`
    // for the angles the law meets (within a turn of zero), where `fmod` returns its
    // argument.
    let r = if angle_rad.abs() < TAU {
        angle_rad
    } else {
        angle_rad % TAU
    };
    let a = if r < 0.0 { r + TAU } else { r };
    if a > PI { a - TAU } else { a }
}

/// The circular mean of a set of headings, in (-pi, pi]; `None` when the set is empty
/// or the headings cancel out (no mean direction).
pub fn circular_mean(headings_rad: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (mut s, mut c, mut n) = (0.0, 0.0, 0usize);
    for h in headings_rad {
        s += h.sin();
        c += h.cos();
        n += 1;
    }
    if n == 0 || s.hypot(c) < 1e-12 * n as f64 {
        return None;
    }
    Some(wrap(s.atan2(c)))
}

/// `sin(a) / a` from `sin_a = sin(a)` (which a caller needing the cosine too gets from
/// one `sin_cos`), with the limit 1 at 0.
///
/// Without a branch: `(sin a + z) / (a + z)` with `z` 1 below 1e-9 and 0 elsewhere,
/// exactly 1 below 1e-9, where `sin a` and `a` differ by far less than the last bit of
/// `1 + a`, and exactly `sin a / a` above. With a branch the compiler computed the sine
/// only where it divides by `a`, apart from the cosine, and a caller's `sin_cos` was
/// two calls of the maths library, not one.
pub fn sinc(a: f64, sin_a: f64) -> f64 {
    let z = if a.abs() < 1e-9 { 1.0 } else { 0.0 };
    (sin_a + z) / (a + z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_lands_in_half_open_interval() {
        assert_eq!(wrap(PI), PI);
        assert!((wrap(-PI) - PI).abs() < 1e-12);
        assert!((wrap(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap(-7.0 * PI) - PI).abs() < 1e-9);
        assert_eq!(wrap(0.25), 0.25);
    }

    #[test]
    fn wrap_is_rem_euclid_bit_for_bit() {
        let reference = |a: f64| {
            let a = a.rem_euclid(TAU);
            if a > PI { a - TAU } else { a }
        };
        let specials = [
            0.0,
            -0.0,
            TAU,
            -TAU,
            PI,
            -PI,
            1e-300,
            -1e-300,
            -1e-17,
            1e300,
            f64::NAN,
            f64::INFINITY,
        ];
        let mut x = 0x2545_f491_4f6c_dd1d_u64;
        let randoms = std::iter::repeat_with(move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // Uniform in about (-40, 40), the law's angles and sums of a few.
            (x >> 11) as f64 / (1u64 << 53) as f64 * 80.0 - 40.0
        });
        for a in specials.into_iter().chain(randoms.take(100_000)) {
            assert_eq!(wrap(a).to_bits(), reference(a).to_bits(), "{a}");
        }
    }

    #[test]
    fn circular_mean_straddles_pi() {
        let m = circular_mean([170f64.to_radians(), -170f64.to_radians()]).unwrap();
        assert!((m.abs() - PI).abs() < 1e-9, "mean {m}");
        assert!(circular_mean([0.0, PI]).is_none());
        assert!(circular_mean(std::iter::empty()).is_none());
    }

    #[test]
    fn sinc_is_continuous_at_zero() {
        assert_eq!(sinc(0.0, 0.0), 1.0);
        assert!((sinc(1e-6, 1e-6f64.sin()) - 1.0).abs() < 1e-12);
        assert!((sinc(PI / 2.0, 1.0) - 2.0 / PI).abs() < 1e-12);
        // Bit for bit the quotient above 1e-9 and 1 below it, on both sides of 0.
        for a in [1e-300f64, 1e-12, 9.99e-10, 1e-9, 1.5e-8, 1e-4, 0.3, 1.0, 3.1] {
            for a in [a, -a] {
                let expected = if a.abs() < 1e-9 { 1.0 } else { a.sin() / a };
                assert_eq!(sinc(a, a.sin()).to_bits(), expected.to_bits(), "{a}");
            }
        }
    }
}
