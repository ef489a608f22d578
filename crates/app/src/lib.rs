//! meshstyle-app: orchestration of meshstyle's commands on top of the geometry core and the
//! differentiable operations.
//!
//! [`info`] (what `meshstyle info` reports), [`render`] (`meshstyle render`), [`style_image`]
//! (style images per level), [`stylize`] (`meshstyle stylize`: Algorithm 1 end to end) and
//! [`interrupt`] (a request to stop from outside).

pub mod farm;
pub mod info;
pub mod interrupt;
mod precision;
pub mod refine;
pub mod render;
pub mod style_image;
pub mod stylize;
mod words;

/// `print!` to stdout, ignoring a write error: a reader that has gone (`meshstyle info … |
/// head`) must not turn into a panic, nor stop a run whose files are still to be written.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($arg)*);
    }};
}

/// `println!` that ignores a write error, as [`out!`].
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// `eprintln!` that ignores a write error: progress and messages to a closed pipe
/// (`meshstyle stylize 2>&1 | head -1`) are lost, the run and its outputs are not.
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// An error and its causes on one line, outermost first, leaving out a cause whose text the
/// message before it already says (libraries often repeat their source in their own message).
pub fn describe_error(error: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if !parts
            .last()
            .is_some_and(|previous| previous.contains(&text))
        {
            parts.push(text);
        }
    }
    parts.join(": ")
}

#[cfg(test)]
mod tests {
    use super::describe_error as describe;

    #[test]
    fn a_cause_the_message_already_says_is_not_repeated() {
        let io = std::io::Error::other("Invalid PNG signature.");
        let error = anyhow::Error::new(io)
            .context("Format error decoding Png: Invalid PNG signature.")
            .context("cannot read the style image bad.png");
        assert_eq!(
            describe(&error),
            "cannot read the style image bad.png: Format error decoding Png: Invalid PNG signature."
        );
        let plain = anyhow::anyhow!("disk full").context("writing out.obj");
        assert_eq!(describe(&plain), "writing out.obj: disk full");
    }
}
