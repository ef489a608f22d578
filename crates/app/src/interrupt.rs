//! A request from outside the process to stop (Ctrl-C, SIGTERM, SIGHUP: the binary's signal
//! handler makes it). The optimisation ends after its current iteration, as with the viewer's
//! "Stop and save": a mesh's outputs are written for the state so far, and a sequence keeps its
//! finished frames and leaves the interrupted one to `--resume`.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

/// When the first stop request came.
static FIRST_REQUEST: OnceLock<Instant> = OnceLock::new();

/// A request within this time of the first is the same one delivered twice: `timeout -s INT`
/// signals the command and then its process group, microseconds apart, where a person
/// pressing Ctrl-C again takes a tenth of a second or more.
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
    let now = Instant::now();
    let first = *FIRST_REQUEST.get_or_init(|| now);
    if !STOP_REQUESTED.swap(true, Ordering::SeqCst) {
        StopRequest::First
    } else if now.duration_since(first) < ECHO_WINDOW {
        StopRequest::Echo
    } else {
        StopRequest::Again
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
