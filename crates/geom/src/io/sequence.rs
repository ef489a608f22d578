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

/// The text before and after a `%d` / `%0Nd` conversion, if `spec` has exactly one.
fn printf_parts(spec: &str) -> Option<(&str, &str)> {
    let start = spec.find('%')?;
    let rest = &spec[start + 1..];
    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
    if rest.as_bytes().get(digits) != Some(&b'd') {
        return None;
    }
    let after = &rest[digits + 1..];
    (!after.contains('%')).then_some((&spec[..start], after))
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
        Some((_, suffix)) if suffix.contains('/') => {
            return Err(error(
                "the frame number must be in the file name, not a directory".into(),
            ));
        }
        Some((prefix, suffix)) => printf_matches(prefix, suffix)?,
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

/// [`missing_numbers`]' result in words: "2, 4, 5" or, where more are missing than listed,
/// "3, 4, … (12 in all)".
pub fn listed_numbers(missing: u64, listed: &[u64]) -> String {
    let mut said: Vec<String> = listed.iter().map(u64::to_string).collect();
    if missing > listed.len() as u64 {
        said.push(format!("… ({missing} in all)"));
    }
    said.join(", ")
}

/// The frame numbers that `paths` (as [`resolve`] orders them) skip where their numbers step
/// evenly elsewhere, the gaps a missing file leaves (`f_1, f_2, f_4` skip 3; `f_10, f_20,
/// f_40` skip 30): how many, and the first [`LISTED_GAPS`] of them. None when a name has no
/// number.
pub fn missing_numbers(paths: &[PathBuf]) -> (u64, Vec<u64>) {
    let numbers: Option<Vec<u64>> = paths
        .iter()
        .map(|p| frame_number(&p.file_name()?.to_string_lossy()))
        .collect();
    let Some(numbers) = numbers else {
        return (0, Vec::new());
    };
    let Some(step) = numbers
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|&d| d > 0)
        .min()
    else {
        return (0, Vec::new());
    };
    let count = numbers
        .windows(2)
        .map(|w| (w[1] - w[0]).div_ceil(step).saturating_sub(1))
        .sum();
    let listed = numbers
        .windows(2)
        .flat_map(|w| (w[0] + step..w[1]).step_by(step as usize))
        .take(LISTED_GAPS)
        .collect();
    (count, listed)
}

/// How many of the missing frame numbers [`missing_numbers`] lists.
pub const LISTED_GAPS: usize = 10;

/// The files `PREFIX<digits>SUFFIX` in the prefix's directory, with their numbers.
fn printf_matches(prefix: &str, suffix: &str) -> Result<Vec<(u64, PathBuf)>> {
    let prefix_path = Path::new(prefix);
    let (directory, name_prefix) = if prefix.ends_with('/') {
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
    let entries = std::fs::read_dir(listing_dir).map_err(|e| GeomError::io(listing_dir, e))?;
    let mut found = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| GeomError::io(listing_dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(middle) = name
            .strip_prefix(name_prefix.as_str())
            .and_then(|rest| rest.strip_suffix(suffix))
        else {
            continue;
        };
        if !middle.is_empty() && middle.bytes().all(|b| b.is_ascii_digit()) {
            found.push((middle.parse().unwrap_or(u64::MAX), directory.join(&name)));
        }
    }
    Ok(found)
}

/// The files a glob matches, with the frame numbers of their names.
/// The number a glob gives a file without one (sorted after all others).
const UNNUMBERED: u64 = u64::MAX;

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
