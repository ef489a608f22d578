//! A request from outside the process to stop (Ctrl-C, SIGTERM, SIGHUP: the binary's signal
//! handler makes it). The optimisation ends after its current iteration, as with the viewer's
//! "Stop and save": a mesh's outputs are written for the state so far, and a sequence keeps its
//! finished frames and leaves the interrupted one to `--resume`.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

/// When the handling of the first stop request ended ([`first_request_handled`]).
static FIRST_HANDLED: OnceLock<Instant> = OnceLock::new();

/// A request within this time of the end of the first one's handling is the same one
/// delivered twice: `timeout -s INT` signals the command and then its process group,
/// microseconds apart, where a person pressing Ctrl-C again takes a tenth of a second or more.
/// It is measured from the end, as the handler prints before it takes the next signal, and a
/// print can block for a while (a full pipe, a log on a network disk).
const ECHO_WINDOW: Duration = Duration::from_millis(20);

/// A stop request beside the ones before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopRequest {
    /// The first: stop after the current step.
    First,
    /// The first again, delivered twice ([`ECHO_WINDOW`]).
    Echo,
    /// A second request: quit at once.
    Again,
}

/// Asks the run to stop; says whether it had been asked already.
pub fn request_stop() -> StopRequest {
    match STOP_REQUESTED.swap(true, Ordering::SeqCst) {
        false => StopRequest::First,
        true => repeated_request(FIRST_HANDLED.get().copied(), Instant::now()),
    }
}

/// Marks the end of the first request's handling, which [`ECHO_WINDOW`] counts from.
pub fn first_request_handled() {
    let _ = FIRST_HANDLED.set(Instant::now());
}

/// A request after the first, at `now`, where the first's handling ended at `handled` (`None`:
/// not yet, so this is the same request).
fn repeated_request(handled: Option<Instant>, now: Instant) -> StopRequest {
    match handled {
        Some(handled) if now.saturating_duration_since(handled) >= ECHO_WINDOW => {
            StopRequest::Again
        }
        _ => StopRequest::Echo,
    }
}

static WORK_CUT_SHORT: AtomicBool = AtomicBool::new(false);

/// Whether the run has been asked to stop.
pub fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::SeqCst)
}

/// For the optimisation, between iterations: whether to stop here, as asked. A stop taken is
/// recorded for [`work_cut_short`].
pub fn stop_here() -> bool {
    let stop = stop_requested();
    if stop {
        WORK_CUT_SHORT.store(true, Ordering::SeqCst);
    }
    stop
}

/// The error of a run stopped before its first iteration, or a sequence's before its first
/// frame was finished: it has nothing to write.
#[derive(Debug)]
pub struct NothingDone;

impl std::fmt::Display for NothingDone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("interrupted before anything was finished: nothing was written")
    }
}

impl std::error::Error for NothingDone {}

/// Between the steps that prepare a run (refinement, factorisation): an error if a stop was
/// asked for, so that a run stopped there ends at once instead of after its first iteration.
pub fn check_before_work() -> Result<(), NothingDone> {
    if stop_here() {
        Err(NothingDone)
    } else {
        Ok(())
    }
}

/// `result`, or None where it is [`NothingDone`].
pub fn none_if_nothing_done<T>(result: anyhow::Result<T>) -> anyhow::Result<Option<T>> {
    match result {
        Err(error) if error.is::<NothingDone>() => Ok(None),
        result => result.map(Some),
    }
}

/// Whether a stop request ended an optimisation before its last iteration (a request that came
/// after it leaves the work whole).
pub fn work_cut_short() -> bool {
    WORK_CUT_SHORT.load(Ordering::SeqCst)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A request just after the first one was handled is its echo; one later is a second
    /// request; one while the first is still being handled is the same request.
    #[test]
    fn a_request_soon_after_the_first_is_its_echo() {
        let handled = Instant::now();
        let soon = handled + ECHO_WINDOW / 4;
        let later = handled + ECHO_WINDOW * 10;
        assert_eq!(repeated_request(Some(handled), soon), StopRequest::Echo);
        assert_eq!(repeated_request(Some(handled), later), StopRequest::Again);
        assert_eq!(repeated_request(None, later), StopRequest::Echo);
    }
}
