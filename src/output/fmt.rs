//! The one number formatter every writer uses.
//!
//! All numbers in every output go through here, so a drawing gives the same bytes on
//! every run and platform, and the formats agree on how a value is rounded:
//!
//! - [`write_fixed`] / [`fixed`] / [`push_fixed`]: a fixed number of decimals, rounded
//!   half away from zero, trailing zeros and a trailing `.` trimmed, never `-0`.
//! - [`write_int`]: an integer.
//! - [`write_shortest`] / [`shortest`]: the shortest representation that reads back as
//!   the same `f64`, for world numbers that may be huge or tiny; valid JSON.
//!
//! Non-finite values never reach the writers (the drawing is validated); debug builds
//! assert that, release builds write `0` rather than `NaN` or `inf` so the output stays
//! parseable.

use std::io::{self, Write};

/// Decimals for SVG page coordinates and lengths, in millimetres: 0.001 mm, a twentieth
/// of the finest plotter step (0.025 mm), so rounding is invisible on paper.
pub const SVG_DECIMALS: u32 = 3;

/// Decimals for JSON page coordinates, in millimetres: 0.000001 mm (one nanometre),
/// enough for consumers that post-process the geometry to see no rounding at all.
pub const JSON_DECIMALS: u32 = 6;

/// `10^d` for every `d` the integer path handles; exact as `u64` and as `f64` (all
/// powers of ten up to 10^22 are exact doubles).
const POW10: [u64; 20] = {
    let mut table = [1u64; 20];
    let mut i = 1;
    while i < table.len() {
        table[i] = table[i - 1] * 10;
        i += 1;
    }
    table
};

/// Largest `decimals` the integer path handles: `10^19` still fits a `u64`.
const MAX_SCALED_DECIMALS: u32 = 19;

/// 2^53: below it every integer is an exact `f64`, so the scaled, rounded value converts
/// to `u64` without loss.
const EXACT_LIMIT: f64 = 9_007_199_254_740_992.0;

/// Room for a sign, 16 integer digits (below 2^53), a point and 19 decimals.
const STACK_LEN: usize = 40;

/// A formatted number: ASCII bytes, on the stack except for the rare huge value.
enum Formatted {
    /// The number is `buf[start..]`.
    Stack { buf: [u8; STACK_LEN], start: usize },
    /// Produced by `format!`, already trimmed.
    Heap(String),
}

impl Formatted {
    fn as_bytes(&self) -> &[u8] {
        match self {
            Formatted::Stack { buf, start } => &buf[*start..],
            Formatted::Heap(s) => s.as_bytes(),
        }
    }
}

const ZERO: Formatted = Formatted::Stack {
    buf: {
        let mut buf = [0u8; STACK_LEN];
        buf[STACK_LEN - 1] = b'0';
        buf
    },
    start: STACK_LEN - 1,
};

/// 2^52: from here on every `f64` is an integer, so rounding leaves it as it is.
const INTEGRAL_FROM: f64 = 4_503_599_627_370_496.0;

/// `x.round()` (halves away from zero), bit for bit, without the call: on targets
/// without SSE4.1 `f64::round` is a library routine, and the writers round two numbers
/// for every point they write.
pub(crate) fn round_half_away(x: f64) -> f64 {
    let a = x.abs();
    // Also NaN and the infinities, which `round` returns as they are.
    if a >= INTEGRAL_FROM || a.is_nan() {
        return x;
    }
    // Below 2^52 the truncation fits an i64 and converts back exactly, and `a - t` is
    // exact (Sterbenz: t ≤ a < 2t, or t is 0), so the comparison with one half decides
    // the rounding exactly as `round` does.
    let t = a as i64 as f64;
    let r = if a - t >= 0.5 { t + 1.0 } else { t };
    // `round` keeps the sign, also of a zero: -0.3 rounds to -0.
    r.copysign(x)
}

fn format_fixed(v: f64, decimals: u32) -> Formatted {
    debug_assert!(v.is_finite(), "non-finite number {v} reached a writer");
    if !v.is_finite() {
        return ZERO;
    }
    if decimals <= MAX_SCALED_DECIMALS {
        // Rounding the scaled value in f64 rounds ties as the number reads in decimal:
        // 1.0005 → 1.001, although that double is a hair below the tie and std's
        // exact-binary rounding prints 1.000. The cost, an error of a few ulps near
        // ties, is far below the last printed decimal.
        let scaled = round_half_away(v.abs() * POW10[decimals as usize] as f64);
        if scaled < EXACT_LIMIT {
            return scaled_digits(scaled as u64, v < 0.0, decimals);
        }
    }
    // Huge values (or absurd decimal counts): the value has no fractional digits worth
    // rounding by hand, and std prints the exact decimal expansion.
    let mut s = format!("{:.*}", decimals as usize, v);
    if s.contains('.') {
        let trimmed = s.trim_end_matches('0').trim_end_matches('.').len();
        s.truncate(trimmed);
    }
    if s == "-0" {
        return ZERO;
    }
    Formatted::Heap(s)
}

/// The two-digit decimal forms of 0..100, `00` to `99`, so digits come two per division.
const PAIRS: [u8; 200] = {
    let mut table = [0u8; 200];
    let mut i = 0;
    while i < 100 {
        table[2 * i] = b'0' + (i / 10) as u8;
        table[2 * i + 1] = b'0' + (i % 10) as u8;
        i += 1;
    }
    table
};

/// Writes the last `count` decimal digits of `v` (leading zeros included) to end just
/// before `buf[pos]`; returns the new start.
fn put_digits(buf: &mut [u8; STACK_LEN], mut pos: usize, mut v: u64, mut count: u32) -> usize {
    while count >= 2 {
        let pair = 2 * (v % 100) as usize;
        v /= 100;
        pos -= 2;
        buf[pos..pos + 2].copy_from_slice(&PAIRS[pair..pair + 2]);
        count -= 2;
    }
    if count == 1 {
        pos -= 1;
        buf[pos] = b'0' + (v % 10) as u8;
    }
    pos
}

/// The number of decimal digits of `v`, at least 1.
fn digit_count(v: u64) -> u32 {
    // POW10[k] ≤ v < POW10[k + 1] for the k found; v = 0 is written as one digit.
    POW10[1..].iter().take_while(|&&p| p <= v).count() as u32 + 1
}

/// Formats `n / 10^decimals`, digits written backwards from the end of the buffer.
fn scaled_digits(n: u64, negative: bool, decimals: u32) -> Formatted {
    if n == 0 {
        // Also where "-0" would come from: a negative value that rounds to zero.
        return ZERO;
    }
    let mut buf = [0u8; STACK_LEN];
    let mut pos = STACK_LEN;
    let pow = POW10[decimals as usize];
    let int = n / pow;
    let mut frac = n % pow;
    if frac != 0 {
        let mut frac_digits = decimals;
        while frac.is_multiple_of(10) {
            frac /= 10;
            frac_digits -= 1;
        }
        pos = put_digits(&mut buf, pos, frac, frac_digits);
        pos -= 1;
        buf[pos] = b'.';
    }
    pos = put_digits(&mut buf, pos, int, digit_count(int));
    if negative {
        pos -= 1;
        buf[pos] = b'-';
    }
    Formatted::Stack { buf, start: pos }
}

/// Writes `v` rounded to `decimals` decimals (half away from zero), without trailing
/// zeros, a trailing `.` or a `-0`. Does not allocate unless `|v|·10^decimals ≥ 2^53`.
pub fn write_fixed(w: &mut impl Write, v: f64, decimals: u32) -> io::Result<()> {
    w.write_all(format_fixed(v, decimals).as_bytes())
}

/// Appends `v` formatted as by [`write_fixed`] to `out`; for writers that build strings.
pub fn push_fixed(out: &mut String, v: f64, decimals: u32) {
    // One copy of the ASCII bytes rather than a push per char.
    let number = format_fixed(v, decimals);
    out.push_str(std::str::from_utf8(number.as_bytes()).expect("formatted numbers are ASCII"));
}

/// `v` formatted as by [`write_fixed`].
pub fn fixed(v: f64, decimals: u32) -> String {
    let mut s = String::new();
    push_fixed(&mut s, v, decimals);
    s
}

/// Writes the integer `i` in decimal.
pub fn write_int(w: &mut impl Write, i: i64) -> io::Result<()> {
    // i64::MIN: 19 digits and a sign.
    let mut buf = [0u8; 20];
    let mut pos = buf.len();
    let mut n = i.unsigned_abs();
    loop {
        pos -= 1;
        buf[pos] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    if i < 0 {
        pos -= 1;
        buf[pos] = b'-';
    }
    w.write_all(&buf[pos..])
}

/// Writes `v` in the shortest form that parses back to the same `f64`, as valid JSON:
/// plain digits for magnitudes in `1e-6..1e15`, exponent form (`1e300`, `1.5e-12`)
/// outside it so huge and tiny values stay short; `-0` is written `0`.
pub fn write_shortest(w: &mut impl Write, v: f64) -> io::Result<()> {
    debug_assert!(v.is_finite(), "non-finite number {v} reached a writer");
    if !v.is_finite() || v == 0.0 {
        return w.write_all(b"0");
    }
    // std's Display and LowerExp without a precision both print the shortest
    // round-trip digits; Display never uses an exponent, LowerExp always does.
    if (1e-6..1e15).contains(&v.abs()) {
        write!(w, "{v}")
    } else {
        write!(w, "{v:e}")
    }
}

/// `v` formatted as by [`write_shortest`].
pub fn shortest(v: f64) -> String {
    let mut out = Vec::new();
    write_shortest(&mut out, v).expect("writing to a Vec cannot fail");
    String::from_utf8(out).expect("formatted numbers are ASCII")
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn int(i: i64) -> String {
        let mut out = Vec::new();
        write_int(&mut out, i).unwrap();
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn rounds_half_away_from_zero() {
        assert_eq!(fixed(0.0005, 3), "0.001");
        assert_eq!(fixed(-0.0005, 3), "-0.001");
        assert_eq!(fixed(1.5, 0), "2");
        assert_eq!(fixed(-1.5, 0), "-2");
        assert_eq!(fixed(2.5, 0), "3");
        assert_eq!(fixed(0.125, 2), "0.13");
        assert_eq!(fixed(1.0005, 3), "1.001");
    }

    #[test]
    fn never_negative_zero() {
        assert_eq!(fixed(-0.0004, 3), "0");
        assert_eq!(fixed(-0.0, 3), "0");
        assert_eq!(fixed(0.0, 0), "0");
        assert_eq!(fixed(-1e-30, 25), "0");
        assert_eq!(shortest(-0.0), "0");
    }

    #[test]
    fn trims_trailing_zeros_and_point() {
        assert_eq!(fixed(1.5, 3), "1.5");
        assert_eq!(fixed(2.0, 3), "2");
        assert_eq!(fixed(10.0, 6), "10");
        assert_eq!(fixed(100.1, 3), "100.1");
        assert_eq!(fixed(0.05, 6), "0.05");
        assert_eq!(fixed(1.9996, 3), "2");
        assert_eq!(fixed(-7.25, 1), "-7.3");
    }

    #[test]
    fn keeps_all_requested_decimals() {
        assert_eq!(fixed(123456.789, 3), "123456.789");
        assert_eq!(fixed(123456.789, 2), "123456.79");
        assert_eq!(fixed(0.001, 3), "0.001");
        assert_eq!(fixed(0.000001, 6), "0.000001");
        assert_eq!(fixed(3.000_001, 6), "3.000001");
    }

    #[test]
    fn tiny_values() {
        assert_eq!(fixed(1e-9, 3), "0");
        assert_eq!(fixed(1e-9, 9), "0.000000001");
        assert_eq!(fixed(-1e-9, 6), "0");
        assert_eq!(fixed(f64::MIN_POSITIVE, 6), "0");
    }

    #[test]
    fn large_values() {
        assert_eq!(fixed(1e15, 0), "1000000000000000");
        // 2^53 and up take the fallback path.
        assert_eq!(fixed(1e20, 3), "100000000000000000000");
        assert_eq!(fixed(-1e20, 3), "-100000000000000000000");
        assert_eq!(fixed(9_007_199_254_740_993.0, 0), "9007199254740992");
        assert_eq!(fixed(4_503_599_627_370_495.5, 1), "4503599627370495.5");
        // Beyond 2^53 the exact decimal expansion of the double, as std prints it.
        assert_eq!(fixed(1e300, 3), format!("{:.0}", 1e300));
        assert_eq!(fixed(1e300, 3).len(), 301);
        assert_eq!(fixed(f64::MAX, 6).len(), 309);
    }

    #[test]
    fn many_decimals_fall_back() {
        assert_eq!(fixed(0.5, 25), "0.5");
        // 0.1·10^19 is past 2^53: the exact expansion of the double, rounded by std.
        assert_eq!(fixed(0.1, 19), "0.1000000000000000056");
        assert_eq!(fixed(0.001, 12), "0.001");
    }

    #[test]
    #[cfg(not(debug_assertions))]
    fn non_finite_written_as_zero() {
        assert_eq!(fixed(f64::NAN, 3), "0");
        assert_eq!(fixed(f64::INFINITY, 3), "0");
        assert_eq!(shortest(f64::NEG_INFINITY), "0");
    }

    #[test]
    #[cfg(debug_assertions)]
    #[should_panic(expected = "non-finite")]
    fn non_finite_asserts_in_debug() {
        fixed(f64::NAN, 3);
    }

    #[test]
    fn round_half_away_is_round() {
        let cases = [
            0.0,
            -0.0,
            0.3,
            -0.3,
            0.5,
            -0.5,
            1.5,
            2.5,
            -2.5,
            0.499_999_999_999_999_94,
            -0.499_999_999_999_999_94,
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            INTEGRAL_FROM,
            INTEGRAL_FROM - 1.0,
            1e300,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for v in cases {
            assert_eq!(round_half_away(v).to_bits(), v.round().to_bits(), "{v}");
        }
        assert!(round_half_away(f64::NAN).is_nan());
    }

    #[test]
    fn write_fixed_matches_fixed() {
        let mut out = Vec::new();
        write_fixed(&mut out, -12.3456, 3).unwrap();
        assert_eq!(out, b"-12.346");
    }

    #[test]
    fn byte_identical_repeat() {
        let values = [
            0.0,
            -0.0004,
            1.5,
            123456.789,
            1e-9,
            1e20,
            -2.71828e-3,
            297.0,
        ];
        let run = || {
            let mut out = Vec::new();
            for v in values {
                write_fixed(&mut out, v, SVG_DECIMALS).unwrap();
                out.push(b' ');
                write_fixed(&mut out, v, JSON_DECIMALS).unwrap();
                out.push(b' ');
                write_shortest(&mut out, v).unwrap();
                out.push(b' ');
            }
            out
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn integers() {
        assert_eq!(int(0), "0");
        assert_eq!(int(7), "7");
        assert_eq!(int(-42), "-42");
        assert_eq!(int(16800), "16800");
        assert_eq!(int(i64::MAX), i64::MAX.to_string());
        assert_eq!(int(i64::MIN), i64::MIN.to_string());
    }

    #[test]
    fn shortest_forms() {
        assert_eq!(shortest(0.25), "0.25");
        assert_eq!(shortest(-3.0), "-3");
        assert_eq!(shortest(0.1), "0.1");
        assert_eq!(shortest(1e-6), "0.000001");
        assert_eq!(shortest(1e-7), "1e-7");
        assert_eq!(shortest(1e15), "1e15");
        assert_eq!(shortest(123456789012345.0), "123456789012345");
        assert_eq!(shortest(1e300), "1e300");
        assert_eq!(shortest(-1.5e-300), "-1.5e-300");
        assert_eq!(shortest(f64::MIN_POSITIVE / 4.0), "5.562684646268003e-309");
    }

    fn finite() -> impl Strategy<Value = f64> {
        prop_oneof![
            -1e6..1e6f64,
            -1e18..1e18f64,
            prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO,
        ]
    }

    proptest! {
        // As many cases as PROPTEST_CASES asks for (256 by default), from a fixed seed.
        #![proptest_config(crate::proptest_config(ProptestConfig::default().cases))]

        #[test]
        fn parses_back_within_half_a_unit(v in finite(), decimals in 0u32..=12) {
            let s = fixed(v, decimals);
            let back: f64 = s.parse().unwrap();
            // Half a unit of the last decimal, plus the relative error of scaling by
            // 10^decimals in f64 (a value a hair below a tie may round up).
            let tolerance = 0.5 / 10f64.powi(decimals as i32) + v.abs() * 4.0 * f64::EPSILON;
            prop_assert!((back - v).abs() <= tolerance, "{v} -> {s}");
            prop_assert!(s != "-0", "{v} -> {s}");
            if let Some((_, frac)) = s.split_once('.') {
                prop_assert!(frac.len() <= decimals as usize);
                prop_assert!(!frac.ends_with('0'));
            }
        }

        #[test]
        fn shortest_round_trips(v in finite()) {
            let s = shortest(v);
            let back: f64 = s.parse().unwrap();
            prop_assert_eq!(back, if v == 0.0 { 0.0 } else { v });
            prop_assert!(serde_json::from_str::<serde_json::Value>(&s).is_ok(), "{}", s);
        }

        #[test]
        fn digits_are_the_decimal_expansion(
            n in prop_oneof![0u64..1_000_000, 0u64..(1u64 << 53)],
            decimals in 0u32..=MAX_SCALED_DECIMALS,
            negative in any::<bool>(),
        ) {
            // What the digits must be: integer part, point, `decimals` digits, trimmed.
            let pow = POW10[decimals as usize];
            let mut want = format!("{}.{:0w$}", n / pow, n % pow, w = decimals as usize);
            want.truncate(want.trim_end_matches('0').trim_end_matches('.').len());
            if negative && n != 0 {
                want.insert(0, '-');
            }
            if n == 0 {
                want = "0".to_string();
            }
            let got = scaled_digits(n, negative, decimals);
            prop_assert_eq!(std::str::from_utf8(got.as_bytes()).unwrap(), want);
        }

        #[test]
        fn round_half_away_matches_round_bitwise(
            v in prop_oneof![
                finite(),
                // Halves and their neighbours, where rounding is decided.
                (-1_000_000i64..1_000_000, -2i64..=2).prop_map(|(i, ulps)| {
                    let h = i as f64 + 0.5;
                    f64::from_bits((h.to_bits() as i64 + ulps) as u64)
                }),
            ]
        ) {
            prop_assert_eq!(round_half_away(v).to_bits(), v.round().to_bits(), "{}", v);
        }

        #[test]
        fn integers_match_std(i in any::<i64>()) {
            prop_assert_eq!(int(i), i.to_string());
        }
    }
}
