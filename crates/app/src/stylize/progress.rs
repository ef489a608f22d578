//! Progress of the optimisation: an indicatif bar per level (iteration, loss, ETA) on a
//! terminal, below a bar over the frames for a sequence; a plain line on stderr every tenth of
//! a level (and one per frame) otherwise; nothing with `--quiet`.

use std::cell::{Cell, RefCell};
use std::io::IsTerminal;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use super::optimize::{Flow, Progress};
use super::stage::MeshState;
use crate::errln;
use crate::info::significant;

/// How progress is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// A bar on a terminal, plain lines otherwise.
    Auto,
    /// Plain lines on stderr.
    Lines,
    Quiet,
}

/// The [`Progress`] of the command line.
pub struct Reporter {
    mode: Mode,
    bars: MultiProgress,
    /// The bar over a sequence's frames.
    frames: RefCell<Option<ProgressBar>>,
    /// The current level's bar.
    bar: RefCell<Option<ProgressBar>>,
    label: RefCell<String>,
    total: Cell<usize>,
    done: Cell<usize>,
    first: Cell<f64>,
    last: Cell<f64>,
}

impl Reporter {
    /// `Auto` becomes `Lines` when stdout or stderr (where the bar draws) is not a terminal.
    pub fn new(mode: Mode) -> Self {
        let terminal = std::io::stdout().is_terminal() && std::io::stderr().is_terminal();
        let mode = match mode {
            Mode::Auto if !terminal => Mode::Lines,
            other => other,
        };
        Self {
            mode,
            bars: MultiProgress::new(),
            frames: RefCell::new(None),
            bar: RefCell::new(None),
            label: RefCell::new(String::new()),
            total: Cell::new(0),
            done: Cell::new(0),
            first: Cell::new(f64::NAN),
            last: Cell::new(f64::NAN),
        }
    }
}

impl Reporter {
    /// The bar over a sequence's `count` frames, above the level bars.
    fn frame_bar(&self, count: usize) -> ProgressBar {
        let bar = ProgressBar::new(count as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix:>28} [{bar:30}] {pos}/{len} frames, {msg} ({elapsed}, ETA {eta})",
            )
            .expect("a valid template")
            .progress_chars("#> "),
        );
        bar.set_prefix("sequence");
        self.bars.add(bar)
    }
}

impl Progress for Reporter {
    fn frame(&self, frame: usize, done: usize, count: usize) {
        match self.mode {
            Mode::Auto => {
                let mut frames = self.frames.borrow_mut();
                let bar = frames.get_or_insert_with(|| self.frame_bar(count));
                bar.set_position(done as u64);
                bar.set_message(format!("frame {frame}"));
            }
            Mode::Lines => errln!("frame {frame} ({}/{count})", done + 1),
            Mode::Quiet => {}
        }
    }

    fn frame_finished(&self) {
        if let Some(bar) = self.frames.borrow().as_ref() {
            bar.inc(1);
            if bar.position() >= bar.length().unwrap_or(0) {
                bar.finish_with_message("done");
            }
        }
    }

    fn warning(&self, text: &str) {
        match self.mode {
            Mode::Auto => self.bars.suspend(|| errln!("warning: {text}")),
            // --quiet silences progress, not what the user must know about the input.
            Mode::Lines | Mode::Quiet => errln!("warning: {text}"),
        }
    }

    fn note(&self, text: &str) {
        match self.mode {
            Mode::Auto => self.bars.suspend(|| errln!("{text}")),
            Mode::Lines => errln!("{text}"),
            Mode::Quiet => {}
        }
    }

    fn start(&self, label: &str, iterations: usize) {
        *self.label.borrow_mut() = label.to_string();
        self.total.set(iterations);
        self.done.set(0);
        if self.mode == Mode::Lines {
            errln!("{label}: {iterations} iterations");
        }
        if self.mode == Mode::Auto {
            let bar = ProgressBar::new(iterations as u64);
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix:>28} [{bar:30}] {pos}/{len} loss {msg} ({elapsed}, ETA {eta})",
                )
                .expect("a valid template")
                .progress_chars("=> "),
            );
            bar.set_prefix(label.to_string());
            *self.bar.borrow_mut() = Some(self.bars.add(bar));
        }
    }

    fn iteration(&self, loss: f64, _current: &dyn Fn() -> MeshState) -> Flow {
        let done = self.done.get() + 1;
        self.done.set(done);
        if done == 1 {
            self.first.set(loss);
        }
        self.last.set(loss);
        match self.mode {
            Mode::Auto => {
                if let Some(bar) = self.bar.borrow().as_ref() {
                    bar.set_message(significant(loss));
                    bar.inc(1);
                }
            }
            Mode::Lines => {
                let total = self.total.get();
                if done == total || done.is_multiple_of(total.div_ceil(10).max(1)) {
                    errln!(
                        "{}: {done}/{total} loss {}",
                        self.label.borrow(),
                        significant(loss)
                    );
                }
            }
            Mode::Quiet => {}
        }
        Flow::Continue
    }

    fn finish(&self) {
        if let Some(bar) = self.bar.borrow_mut().take() {
            // A sequence's frame bar stays; its levels' bars give way to the next frame's.
            if self.frames.borrow().is_some() {
                bar.finish_and_clear();
                return;
            }
            bar.finish_with_message(format!(
                "{} (from {})",
                significant(self.last.get()),
                significant(self.first.get())
            ));
        }
    }
}
