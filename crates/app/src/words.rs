//! Counts and numbers in messages: words that agree with a count, large counts rounded, and
//! settings' values as written or, when huge or tiny, in scientific notation.

/// The words that agree with `count` of something: `one`'s for 1, `many`'s otherwise.
pub fn agreeing<const N: usize>(
    count: usize,
    one: [&'static str; N],
    many: [&'static str; N],
) -> [&'static str; N] {
    if count == 1 { one } else { many }
}

/// How a warning said of its first frame counts the `others` it holds for: " (and 2 other
/// frames)", nothing for none.
pub fn other_frames(others: usize) -> String {
    match others {
        0 => String::new(),
        n => format!(" (and {n} other {})", agreeing(n, ["frame"], ["frames"])[0]),
    }
}

/// `count` as a message gives it: whole below 100,000, else in millions ("2.8M").
pub fn rounded_count(count: u128) -> String {
    match count < 100_000 {
        true => count.to_string(),
        false => format!("{:.1}M", count as f64 / 1e6),
    }
}

/// A setting's value as an error shows it: as written for everyday numbers, in scientific
/// notation for huge and tiny ones (`1e30` was shown as 31 digits).
pub fn shown<T>(x: T) -> String
where
    T: Copy + Into<f64> + std::fmt::Display + std::fmt::LowerExp,
{
    let magnitude = x.into().abs();
    match magnitude >= 1e6 || (magnitude < 1e-4 && magnitude > 0.0) {
        true => format!("{x:e}"),
        false => format!("{x}"),
    }
}

/// `bytes` of memory as a message gives them: to three significant digits, in GB from 1 GB,
/// in MB from 1 MB, else in kB (so that two sizes a message compares rarely read the same).
pub fn bytes_said(bytes: u64) -> String {
    let (value, unit) = match bytes {
        b if b >= 999_500_000 => (b as f64 / 1e9, "GB"),
        b if b >= 999_500 => (b as f64 / 1e6, "MB"),
        b => (b as f64 / 1e3, "kB"),
    };
    let decimals = match value {
        v if v >= 99.95 => 0,
        v if v >= 9.995 => 1,
        _ => 2,
    };
    format!("{value:.decimals$} {unit}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_read_as_words() {
        assert_eq!(
            agreeing(1, ["frame", "is"], ["frames", "are"]),
            ["frame", "is"]
        );
        assert_eq!(agreeing(0, ["frame"], ["frames"]), ["frames"]);
        assert_eq!(rounded_count(99_999), "99999");
        assert_eq!(
            [0, 1, 2].map(other_frames),
            ["", " (and 1 other frame)", " (and 2 other frames)"].map(String::from)
        );
        assert_eq!(rounded_count(2_750_000), "2.8M");
        let said = [
            3_200_000_000,
            1_040_000_000,
            999_950_000,
            9_300_000,
            40_000,
            109_300_000_000,
        ];
        assert_eq!(
            said.map(bytes_said),
            [
                "3.20 GB", "1.04 GB", "1.00 GB", "9.30 MB", "40.0 kB", "109 GB"
            ]
            .map(String::from)
        );
        assert_eq!(
            (shown(20f32), shown(1e30f32), shown(1e-30f32)),
            ("20".into(), "1e30".into(), "1e-30".into())
        );
    }
}
