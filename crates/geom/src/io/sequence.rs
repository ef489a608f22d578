//! Resolving a sequence argument to its frame files, in numeric order.
//!
//! Two spellings: a printf-style pattern with one integer conversion (`cloth_%04d.obj`, `%d`),
//! or a glob (`frames/liquid_*.obj`). Either way frames are ordered by the number in the file
//! name (the last run of digits), so `f_10` follows `f_9`.

use std::path::{Path, PathBuf};

use crate::error::{GeomError, Result};

/// Whether `spec` is a sequence pattern (printf `%d` or glob characters) rather than one file:
/// a file that exists under that very name (`spot [v2].obj`, `mesh_50%done.obj`) is the file.
pub fn is_pattern(spec: &str) -> bool {
    (printf_parts(spec).is_some() || spec.contains(['*', '?', '['])) && !Path::new(spec).is_file()
}

/// A printf pattern's one integer conversion: the text before and after it, and the digits
/// `%0Nd` pads the number to (0 for `%d` and `%Nd`, which take any number of digits).
struct Printf<'a> {
    prefix: &'a str,
    /// The conversion as written (`%04d`).
    conversion: &'a str,
    suffix: &'a str,
    padding: usize,
}

impl Printf<'_> {
    /// Whether printf would write `number`'s digits as `digits` (`%04d`: 0012 and 12345, not 012
    /// nor 00012).
    fn writes(&self, digits: &str) -> bool {
        self.padding == 0
            || digits.len() == self.padding
            || (digits.len() > self.padding && !digits.starts_with('0'))
    }
}

/// `spec`'s `%d` / `%0Nd` conversion, if it has exactly one.
fn printf_parts(spec: &str) -> Option<Printf<'_>> {
    let start = spec.find('%')?;
    let conversion = conversion(&spec[start..]).filter(|c| is_frame_number(c))?;
    let suffix = &spec[start + conversion.len()..];
    let width = &conversion[1..conversion.len() - 1];
    let padding = match width.starts_with('0') {
        true => width.parse().unwrap_or(0),
        false => 0,
    };
    (!suffix.contains('%')).then_some(Printf {
        prefix: &spec[..start],
        conversion,
        suffix,
        padding,
    })
}

/// Whether a printf `conversion` is a frame number's: `%d` or `%Nd` / `%0Nd`.
fn is_frame_number(conversion: &str) -> bool {
    conversion
        .strip_prefix('%')
        .and_then(|c| c.strip_suffix('d'))
        .is_some_and(|width| width.bytes().all(|b| b.is_ascii_digit()))
}

/// What to tell a user whose `spec` names no file but reads as a printf pattern that is not
/// one ([`printf_parts`]): a conversion other than a frame number's in its file name (`%s`,
/// `%ld`, `%2F`), or more than one `%d`. `None` where it is a file or a pattern.
pub fn unknown_conversion(spec: &str) -> Option<String> {
    if Path::new(spec).exists() || printf_parts(spec).is_some() {
        return None;
    }
    let name = spec.rsplit('/').next().unwrap_or(spec);
    let conversions: Vec<&str> = name
        .match_indices('%')
        .filter_map(|(i, _)| conversion(&name[i..]))
        .collect();
    let advice = "a pattern takes one %d or %0Nd (cloth_%04d.obj), or is a glob (cloth_*.obj)";
    match conversions.iter().find(|c| !is_frame_number(c)) {
        Some(&"%%") => Some(format!(
            "no such file; read as a pattern, %% is a literal %, which a pattern does not take: \
             {advice}"
        )),
        Some(other) => Some(format!(
            "no such file; read as a pattern, {other} is not a frame number's conversion: {advice}"
        )),
        None if conversions.len() > 1 => Some(format!(
            "no such file; read as a pattern, it has {} frame-number conversions: {advice}",
            conversions.len()
        )),
        None => None,
    }
}

/// The printf conversion `text` starts with (`%`, flags, width and precision, length
/// modifiers, a letter; or `%%`), if any.
fn conversion(text: &str) -> Option<&str> {
    let rest = text.strip_prefix('%')?;
    if rest.starts_with('%') {
        return Some(&text[..2]);
    }
    let count = |from: usize, allowed: &[u8]| {
        rest[from..]
            .bytes()
            .take_while(|b| allowed.contains(b))
            .count()
    };
    let flags = count(0, b"-+ #'0123456789.*");
    let modifiers = count(flags, b"hlLqjzt");
    let letter = rest[flags + modifiers..]
        .chars()
        .next()
        .filter(char::is_ascii_alphabetic)?;
    Some(&text[..1 + flags + modifiers + letter.len_utf8()])
}

/// Where a file name's frame number lies: its last run of ASCII digits.
fn frame_digits(name: &str) -> Option<std::ops::Range<usize>> {
    let end = name.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = name[..end]
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    Some(start..end)
}

/// The frame number of a file name: its last run of ASCII digits.
fn frame_number(name: &str) -> Option<u64> {
    name[frame_digits(name)?].parse().ok()
}

/// Whether two paths of one frame number differ only in its zero padding or in their
/// extensions (`f_2.obj`, `f_02.obj`, `f_2.ply`), so that nothing orders them.
fn differ_in_padding_only(a: &Path, b: &Path) -> bool {
    let stripped = |p: &Path| {
        let name = p.file_stem()?.to_string_lossy().into_owned();
        let digits = frame_digits(&name)?;
        Some((
            p.parent().map(Path::to_path_buf),
            name[..digits.start].to_string() + &name[digits.end..],
        ))
    };
    stripped(a).is_some_and(|s| Some(s) == stripped(b))
}

/// The existing files of a sequence pattern or glob, sorted by frame number.
pub fn resolve(spec: &str) -> Result<Vec<PathBuf>> {
    let error = |message: String| GeomError::Sequence {
        pattern: spec.to_string(),
        message,
    };
    let mut numbered = match printf_parts(spec) {
        Some(printf) if printf.suffix.contains('/') => {
            return Err(error(
                "the frame number must be in the file name, not a directory".into(),
            ));
        }
        Some(printf) => printf_matches(&printf).map_err(|e| match e {
            PrintfListing::PaddedOtherwise(paths) => error(padded_otherwise(&paths, &printf)),
            PrintfListing::Io(e) => e,
        })?,
        None => glob_matches(spec).map_err(|e| error(format!("invalid glob: {e}")))?,
    };
    if numbered.is_empty() {
        return Err(error("no files match".into()));
    }
    numbered.sort();
    // A glob's file without a number among numbered ones is another file in the frames'
    // folder (a collider, a rest pose), not a frame: it would be put last.
    let unnumbered = numbered.iter().find(|(n, _)| *n == UNNUMBERED);
    if let (Some((_, stray)), Some((first, _))) = (unnumbered, numbered.first())
        && *first != UNNUMBERED
    {
        return Err(error(format!(
            "{} has no frame number in its name, unlike the other files it matches: make the \
             glob match the frames only (e.g. name_*.obj)",
            stray.display()
        )));
    }
    // In a printf pattern two files of one number differ only in zero padding (`f_2`,
    // `f_0002`), and so may a glob's (`f_*.obj`), or in their extensions (`f_*`). A glob's
    // names may also all end in one
    // number (`scan2_*.obj`): those keep the paths' order.
    let printf = printf_parts(spec).is_some();
    if let Some(pair) = numbered.windows(2).find(|pair| {
        pair[0].0 == pair[1].0
            && pair[0].0 != UNNUMBERED
            && (printf || differ_in_padding_only(&pair[0].1, &pair[1].1))
    }) {
        return Err(error(format!(
            "{} and {} both have the frame number {}, so their order is unknown",
            pair[0].1.display(),
            pair[1].1.display(),
            pair[0].0
        )));
    }
    Ok(numbered.into_iter().map(|(_, p)| p).collect())
}

/// The refusal of `paths` (sorted, at least one), whose numbers are padded otherwise than
/// `printf` writes them.
fn padded_otherwise(paths: &[PathBuf], printf: &Printf) -> String {
    let more = match paths.len() {
        1 => String::new(),
        n => format!(" (and {} more)", n - 1),
    };
    format!(
        "{}{more} has its number padded otherwise than the pattern's {} writes it ({} digits, \
         more only without leading zeros): rename the files to one padding, or give the pattern \
         theirs",
        paths[0].display(),
        printf.conversion,
        printf.padding
    )
}

/// The frame numbers a sequence's files skip ([`missing_numbers`]): how many, and the first
/// [`LISTED_GAPS`] of them.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct MissingNumbers {
    pub count: u64,
    pub first: Vec<u64>,
}

impl MissingNumbers {
    /// In words: "2, 4, 5" or, where more are missing than listed, "3, 4, … (12 in all)".
    pub fn listed(&self) -> String {
        let mut said: Vec<String> = self.first.iter().map(u64::to_string).collect();
        if self.count > self.first.len() as u64 {
            said.push(format!("… ({} in all)", self.count));
        }
        said.join(", ")
    }
}

/// The frame numbers that `paths` (as [`resolve`] orders them) skip where their numbers step
/// evenly elsewhere, by the smallest step between two of them, the gaps a missing file leaves
/// (`f_1, f_2, f_4` skip 3; `f_10, f_20, f_40` skip 30; `f_3, f_5` step by 2 and skip none).
/// Empty when a name has no number.
pub fn missing_numbers(paths: &[PathBuf]) -> MissingNumbers {
    let numbers: Option<Vec<u64>> = paths
        .iter()
        .map(|p| frame_number(&p.file_name()?.to_string_lossy()))
        .collect();
    let Some(numbers) = numbers else {
        return MissingNumbers::default();
    };
    let Some(step) = numbers
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|&d| d > 0)
        .min()
    else {
        return MissingNumbers::default();
    };
    let count = numbers
        .windows(2)
        .map(|w| (w[1] - w[0]).div_ceil(step).saturating_sub(1))
        .sum();
    let first = numbers
        .windows(2)
        .flat_map(|w| (w[0] + step..w[1]).step_by(step as usize))
        .take(LISTED_GAPS)
        .collect();
    MissingNumbers { count, first }
}

/// How many of the missing frame numbers [`missing_numbers`] lists.
pub const LISTED_GAPS: usize = 10;

/// Why a printf pattern's files cannot be listed.
enum PrintfListing {
    /// These files (sorted) have the pattern's prefix and suffix around a number padded
    /// otherwise than the pattern writes it (`f_1.obj` for `f_%02d.obj`): frames of either
    /// padding are the user's, and taking some of them would drop the others silently.
    PaddedOtherwise(Vec<PathBuf>),
    Io(GeomError),
}

/// The files `PREFIX<digits>SUFFIX` in the prefix's directory, with their numbers; each must
/// have its digits as printf writes them ([`Printf::writes`]).
fn printf_matches(printf: &Printf) -> std::result::Result<Vec<(u64, PathBuf)>, PrintfListing> {
    let prefix_path = Path::new(printf.prefix);
    let (directory, name_prefix) = if printf.prefix.ends_with('/') {
        (prefix_path.to_path_buf(), String::new())
    } else {
        (
            prefix_path
                .parent()
                .map(Path::to_path_buf)
                .unwrap_or_default(),
            prefix_path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
        )
    };
    let listing_dir = if directory.as_os_str().is_empty() {
        Path::new(".")
    } else {
        &directory
    };
    let io = |e| PrintfListing::Io(GeomError::io(listing_dir, e));
    let (mut found, mut padded_otherwise) = (Vec::new(), Vec::new());
    for entry in std::fs::read_dir(listing_dir).map_err(io)? {
        let name = entry
            .map_err(io)?
            .file_name()
            .to_string_lossy()
            .into_owned();
        let Some(middle) = name
            .strip_prefix(name_prefix.as_str())
            .and_then(|rest| rest.strip_suffix(printf.suffix))
            .filter(|m| !m.is_empty() && m.bytes().all(|b| b.is_ascii_digit()))
        else {
            continue;
        };
        match printf.writes(middle) {
            true => found.push((middle.parse().unwrap_or(u64::MAX), directory.join(&name))),
            false => padded_otherwise.push(directory.join(&name)),
        }
    }
    padded_otherwise.sort();
    match padded_otherwise.is_empty() {
        true => Ok(found),
        false => Err(PrintfListing::PaddedOtherwise(padded_otherwise)),
    }
}

/// The number a glob gives a file without one (sorted after all others).
const UNNUMBERED: u64 = u64::MAX;

/// The files a glob matches, with the frame numbers of their names.
fn glob_matches(spec: &str) -> std::result::Result<Vec<(u64, PathBuf)>, glob::PatternError> {
    Ok(glob::glob(spec)?
        .filter_map(std::result::Result::ok)
        .filter(|p| p.is_file())
        .map(|p| {
            let n = p
                .file_name()
                .and_then(|n| frame_number(&n.to_string_lossy()))
                .unwrap_or(UNNUMBERED);
            (n, p)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::printf_parts;

    /// `%0Nd` takes the digits printf writes: N of them, or more without a leading zero;
    /// `%d` and `%Nd` take any.
    #[test]
    fn a_padded_conversion_takes_the_digits_printf_writes() {
        let padded = printf_parts("f_%04d.obj").unwrap();
        assert_eq!(
            (padded.prefix, padded.suffix, padded.padding),
            ("f_", ".obj", 4)
        );
        let taken = ["0001", "0012", "9999", "12345"].map(|d| padded.writes(d));
        assert_eq!(taken, [true; 4]);
        let refused = ["1", "012", "00012", "01234"].map(|d| padded.writes(d));
        assert_eq!(refused, [false; 4]);
        for spec in ["f_%d.obj", "f_%4d.obj", "f_%0d.obj"] {
            let any = printf_parts(spec).unwrap();
            assert!(
                ["1", "0001", "00012"].iter().all(|d| any.writes(d)),
                "{spec}"
            );
        }
        assert!(printf_parts("f_%s.obj").is_none() && printf_parts("f_%d_%d.obj").is_none());
    }
}
