//! Counts in words, for messages: words that agree with a count, and large counts rounded.

/// The words that agree with `count` of something: `one`'s for 1, `many`'s otherwise.
pub fn agreeing<const N: usize>(
    count: usize,
    one: [&'static str; N],
    many: [&'static str; N],
) -> [&'static str; N] {
    if count == 1 { one } else { many }
}

/// `count` as a message gives it: whole below 100,000, else in millions ("2.8M").
pub fn rounded_count(count: u128) -> String {
    match count < 100_000 {
        true => count.to_string(),
        false => format!("{:.1}M", count as f64 / 1e6),
    }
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
        assert_eq!(rounded_count(2_750_000), "2.8M");
    }
}
