//! Fast text for the telemetry's numbers: exactly what `{:?}` prints for an `f64` (and
//! `{}` for an integer), several times faster, so a run's CSV is not bound by formatting.
//!
//! Both `{:?}` and [`zmij`] print the shortest decimal that reads back as the same `f64`,
//! and of the shortest ones the nearest. They differ in two ways only, and this module
//! takes `{:?}`'s side in both: the exponent form (`{:?}` uses it below 1e-4 and from
//! 1e16, without a `+`), and an exact tie between two nearest shortest decimals (the two
//! round it differently). A tie needs the value to be exactly halfway between them, which
//! fixes its lowest set bit; a value whose lowest bit is anywhere else takes `zmij`'s text,
//! and the rare rest (and 1e-5..1e-4, and from 1e16, where the forms differ) takes `{:?}`'s.

use std::fmt::Write;

/// Append `v` as `{:?}` prints it.
pub fn push_f64(out: &mut String, v: f64) {
    let a = v.abs();
    // zmij writes the plain form for decimal exponents -5..=15 and the exponent form below
    // them as `{:?}` does (`1.25e-7`): only 1e-5..1e-4, plain for one and not the other,
    // and from 1e16, where zmij writes `e+16`, are left to `{:?}`.
    if a < 1e-5 || (1e-4..1e16).contains(&a) {
        let mut buf = zmij::Buffer::new();
        let text = buf.format_finite(v);
        if v == 0.0 || !tie_possible(v) || last_digit(text).is_some_and(|e| lowest_bit(v) != e - 1)
        {
            out.push_str(text);
            return;
        }
    }
    // Writing into a String cannot fail.
    let _ = write!(out, "{v:?}");
}

/// Append `v` as `{}` prints it.
pub fn push_u64(out: &mut String, mut v: u64) {
    let mut buf = [0u8; 20];
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    // For the short numbers of a row (ids, modes, steps) this beats one `push_str`.
    out.extend(buf[i..].iter().map(|&b| char::from(b)));
}

/// In a shortest decimal in plain form (`-12.5`, `0.00123`, `1200.0`), the power of ten
/// its last significant digit is worth; none for the exponent form.
///
/// A value exactly halfway between two shortest decimals whose last digit is worth `10^e`
/// is `(2d + 1) * 10^e / 2`, whose lowest set bit is `2^(e - 1)` (`(2d + 1) * 5^e` is odd,
/// and for `e < 0` it must be divisible by `5^-e` to be a binary number at all): a value
/// whose lowest bit is anywhere else is no tie.
fn last_digit(text: &str) -> Option<i32> {
    let (mut point, mut last_nonzero, mut len) = (None, 0, 0);
    for (i, b) in text.bytes().enumerate() {
        match b {
            b'.' => point = Some(i),
            b'e' => return None,
            b'1'..=b'9' => last_nonzero = i,
            _ => {}
        }
        len = i + 1;
    }
    let point = point.unwrap_or(len);
    Some(if last_nonzero > point {
        point as i32 - last_nonzero as i32
    } else {
        (point - last_nonzero - 1) as i32
    })
}

/// Whether `v` (finite, not 0) has a lowest set bit high enough for a tie: a shortest
/// decimal has at most 17 significant digits, so its last digit is worth at least
/// `10^(p - 16)` for `v`'s decimal exponent `p`, and a tie's lowest bit is at least
/// `2^(p - 17)`. Most values, with their 53 bits all used, are far from that and need no
/// look at their digits.
fn tie_possible(v: f64) -> bool {
    let binary_exp = ((v.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    // floor(binary_exp * log10 2), one less to stay on the safe side.
    let p = ((binary_exp * 78_913) >> 18) - 1;
    lowest_bit(v) >= p - 17
}

/// The exponent of `v`'s lowest set bit (`v != 0`, finite): `v = odd * 2^lowest_bit`.
fn lowest_bit(v: f64) -> i32 {
    let bits = v.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1 << 52) - 1);
    let (mantissa, scale) = if exp == 0 {
        (frac, -1074)
    } else {
        (frac | (1 << 52), exp - 1075)
    };
    scale + mantissa.trailing_zeros() as i32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same_as_debug(v: f64) {
        let mut out = String::new();
        push_f64(&mut out, v);
        assert_eq!(out, format!("{v:?}"), "bits {:#x}", v.to_bits());
    }

    #[test]
    fn floats_print_as_debug_prints_them() {
        let special = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            0.1,
            1e-4,
            9.999e-5,
            1e-7,
            1e15,
            1e16,
            9.999999999999998e15,
            717_707_784_895.0 + 0.15625,
            581_340_081_208_420.0 + 0.25,
            5e-324,
            f64::MIN_POSITIVE,
            f64::MAX,
            0.35000000000000003,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        special.into_iter().for_each(same_as_debug);
        // Around the edges of the two forms, a thousand doubles either side.
        for edge in [1e-5, 1e-4, 1e16, 1e-300, f64::MIN_POSITIVE] {
            for d in -1000i64..=1000 {
                let v = f64::from_bits(edge.to_bits().wrapping_add_signed(d));
                same_as_debug(v);
                same_as_debug(-v);
            }
        }
        // xorshift: any bit pattern, positions on a map, 1/20 steps, every magnitude.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for _ in 0..300_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            same_as_debug(f64::from_bits(x));
            let w = (x >> 11) as f64 / (1u64 << 53) as f64 * 2000.0 - 1000.0;
            same_as_debug(w);
            same_as_debug((w * 20.0).round() / 20.0);
            same_as_debug(w * 10f64.powi((x % 40) as i32 - 20));
            // The tiny residuals of a run (a velocity of 1e-14 m/s), every exponent form.
            same_as_debug(w * 10f64.powi(-((x % 320) as i32) - 6));
        }
    }

    #[test]
    fn exact_ties_print_as_debug_prints_them() {
        // Values exactly halfway between two 16- or 17-digit decimals, at every magnitude
        // where a double has them: odd multiples of 2^k for a range of k.
        let mut x: u64 = 12345;
        let mut ties = 0;
        for k in -60..40 {
            for _ in 0..2_000 {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let odd = ((x >> 12) | 1) as f64;
                let v = odd * 2f64.powi(k);
                let mut out = String::new();
                push_f64(&mut out, v);
                let debug = format!("{v:?}");
                assert_eq!(out, debug, "bits {:#x}", v.to_bits());
                let zmij = zmij::Buffer::new().format_finite(v).to_string();
                ties += usize::from(zmij != debug && !debug.contains('e'));
            }
        }
        // The test exercises the tie rule: zmij alone would have printed some differently.
        assert!(ties > 0);
    }

    #[test]
    fn integers_print_as_display_prints_them() {
        let powers = (0..20).flat_map(|k| {
            let p = 10u64.pow(k);
            [p - 1, p, p + 1]
        });
        let mut out = String::from("x");
        let mut expected = out.clone();
        for v in powers.chain([255, 1_000_000, u64::MAX - 1, u64::MAX]) {
            push_u64(&mut out, v);
            expected.push_str(&v.to_string());
            assert_eq!(out, expected);
        }
    }
}
