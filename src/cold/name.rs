//! COLD frame file names: `t<unix_time>_x<x>_y<y>_a<yaw>.jpeg` — the name is the ground-truth pose.

use std::fmt;

/// A parsed frame file name: capture time and pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameName {
    /// Capture time in microseconds since the Unix epoch (exact: COLD writes 6 decimals).
    pub time_us: i64,
    /// Position x in metres.
    pub x: f64,
    /// Position y in metres.
    pub y: f64,
    /// Heading in radians (right-handed frame, z up).
    pub yaw: f64,
}

/// Why a file name is not a COLD frame name; the message says what was expected where.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NameError(pub String);

impl fmt::Display for NameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NameError {}

impl FrameName {
    /// Parses a file name (no directory) with the strict grammar
    /// `t<digits>[.<1-6 digits>]_x<dec>_y<dec>_a<dec>.jpeg`, where `<dec>` is `-?<digits>[.<digits>]`:
    /// no `+`, no exponent, no spaces.
    ///
    /// ```
    /// use coldforge::cold::FrameName;
    /// let f = FrameName::parse("t1152904768.768371_x-8.640943_y2.861793_a-0.209387.jpeg").unwrap();
    /// assert_eq!(f.time_us, 1_152_904_768_768_371);
    /// assert_eq!(f.x, -8.640943);
    /// ```
    ///
    /// # Errors
    /// A [`NameError`] that names the part of the name that does not match.
    pub fn parse(name: &str) -> Result<FrameName, NameError> {
        let stem = name
            .strip_suffix(".jpeg")
            .ok_or_else(|| NameError(format!("`{name}`: expected the extension `.jpeg`")))?;
        let rest = stem
            .strip_prefix('t')
            .ok_or_else(|| NameError(format!("`{name}`: expected `t<time>` at the start")))?;
        let (time, rest) = split_field(name, rest, "_x", "time")?;
        let (x, rest) = split_field(name, rest, "_y", "x")?;
        let (y, yaw) = split_field(name, rest, "_a", "y")?;
        Ok(FrameName {
            time_us: parse_time_us(time).ok_or_else(|| {
                NameError(format!(
                    "`{name}`: time `{time}` is not <digits>[.<up to 6 digits>]"
                ))
            })?,
            x: parse_decimal(name, x, "x")?,
            y: parse_decimal(name, y, "y")?,
            yaw: parse_decimal(name, yaw, "a (yaw)")?,
        })
    }

    /// The canonical file name, with COLD's 6 decimals everywhere.
    pub fn file_name(&self) -> String {
        let secs = self.time_us.div_euclid(1_000_000);
        let micros = self.time_us.rem_euclid(1_000_000);
        format!(
            "t{secs}.{micros:06}_x{}_y{}_a{}.jpeg",
            fixed6(self.x),
            fixed6(self.y),
            fixed6(self.yaw)
        )
    }
}

/// Formats with 6 decimals, never writing `-0.000000` (a value that rounds to zero is written `0.000000`).
pub fn fixed6(v: f64) -> String {
    let s = format!("{v:.6}");
    if s == "-0.000000" {
        "0.000000".into()
    } else {
        s
    }
}

fn split_field<'a>(
    name: &str,
    rest: &'a str,
    next: &str,
    field: &str,
) -> Result<(&'a str, &'a str), NameError> {
    rest.split_once(next).ok_or_else(|| {
        NameError(format!(
            "`{name}`: expected `{next}` after the {field} field"
        ))
    })
}

fn is_digits(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit())
}

fn parse_time_us(s: &str) -> Option<i64> {
    let (int, frac) = s.split_once('.').unwrap_or((s, ""));
    if !is_digits(int) || int.len() > 12 || (s.contains('.') && !is_digits(frac)) || frac.len() > 6
    {
        return None;
    }
    let micros: i64 = format!("{frac:0<6}").parse().ok()?;
    int.parse::<i64>()
        .ok()?
        .checked_mul(1_000_000)?
        .checked_add(micros)
}

fn parse_decimal(name: &str, s: &str, field: &str) -> Result<f64, NameError> {
    let bad = || {
        NameError(format!(
            "`{name}`: {field} `{s}` is not a decimal number like -8.640943"
        ))
    };
    let body = s.strip_prefix('-').unwrap_or(s);
    let (int, frac) = body.split_once('.').unwrap_or((body, ""));
    if !is_digits(int) || int.len() > 9 || (body.contains('.') && !is_digits(frac)) {
        return Err(bad());
    }
    s.parse().map_err(|_| bad())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_spec_example() {
        let f =
            FrameName::parse("t1152904768.768371_x-8.640943_y2.861793_a-0.209387.jpeg").unwrap();
        assert_eq!(f.time_us, 1_152_904_768_768_371);
        assert_eq!((f.x, f.y, f.yaw), (-8.640943, 2.861793, -0.209387));
        assert_eq!(
            f.file_name(),
            "t1152904768.768371_x-8.640943_y2.861793_a-0.209387.jpeg"
        );
    }

    #[test]
    fn short_time_fraction_is_exact_microseconds() {
        let f = FrameName::parse("t10.5_x0_y1_a2.jpeg").unwrap();
        assert_eq!(f.time_us, 10_500_000);
    }

    #[test]
    fn rejects_malformed_names_saying_which_field() {
        let cases = [
            ("t1.0_x1_y2_a3.jpg", "extension"),
            ("x1_y2_a3.jpeg", "t<time>"),
            ("t1.0_x+1_y2_a3.jpeg", "x `+1`"),
            ("t1.0_x1e3_y2_a3.jpeg", "x `1e3`"),
            ("t1.0_x1_y2.jpeg", "`_a`"),
            ("t1.0_x1_y_a3.jpeg", "y ``"),
            ("t1.1234567_x1_y2_a3.jpeg", "time"),
            ("t1.0_x1_y2_a3..5.jpeg", "a (yaw) `3..5`"),
            ("t1.0_x1_y2_a-.jpeg", "a (yaw)"),
            ("t1.0_x1_y2_anan.jpeg", "a (yaw)"),
        ];
        for (name, needle) in cases {
            let err = FrameName::parse(name).expect_err(name).to_string();
            assert!(err.contains(needle), "{name}: {err}");
        }
    }

    #[test]
    fn never_writes_negative_zero() {
        let f = FrameName {
            time_us: 5,
            x: -1e-9,
            y: 0.0,
            yaw: -0.0,
        };
        assert_eq!(
            f.file_name(),
            "t0.000005_x0.000000_y0.000000_a0.000000.jpeg"
        );
    }
}
