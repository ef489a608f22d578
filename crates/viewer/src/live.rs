//! A stylization followed live: the optimisation runs on a worker thread with a [`Progress`]
//! that sends its losses and, a few times a second, the mesh's state to the window, and that
//! pauses or stops the run when the window asks.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use meshstyle_app::stylize::Summary;
use meshstyle_app::stylize::optimize::{Flow, Progress};
use meshstyle_app::stylize::stage::MeshState;
use meshstyle_geom::Mesh;

/// What the worker tells the window.
pub enum Update {
    /// The mesh being optimised (the input after refinement).
    Input(Mesh),
    /// A level starts.
    Level { label: String, iterations: usize },
    /// An iteration's loss, with the state after it now and then.
    Iteration { loss: f64, state: Option<MeshState> },
    /// The run ended: its summary and the stylized mesh as written, or why it failed.
    Finished(Result<(Summary, Mesh), String>),
}

/// What the window tells the worker: pause, resume, stop (and save what there is).
#[derive(Default)]
pub struct Control {
    paused: Mutex<bool>,
    resumed: Condvar,
    stop: AtomicBool,
}

impl Control {
    pub fn set_paused(&self, paused: bool) {
        *self.paused.lock().expect("not poisoned") = paused;
        self.resumed.notify_all();
    }

    pub fn is_paused(&self) -> bool {
        *self.paused.lock().expect("not poisoned")
    }

    /// Stops the run after the current iteration (waking it if paused); the outputs of the
    /// state so far are written as usual.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
        self.set_paused(false);
    }

    pub fn is_stopped(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// Blocks while paused.
    fn wait_while_paused(&self) {
        let mut paused = self.paused.lock().expect("not poisoned");
        while *paused {
            paused = self.resumed.wait(paused).expect("not poisoned");
        }
    }
}

/// How often the mesh's state goes to the window.
const SNAPSHOT_INTERVAL: Duration = Duration::from_millis(250);
/// How soon the window redraws after an iteration.
const REDRAW_INTERVAL: Duration = Duration::from_millis(250);

/// The worker's [`Progress`]: updates over a channel, a repaint request with each.
pub struct LiveProgress {
    updates: Sender<Update>,
    control: Arc<Control>,
    repaint: egui::Context,
    last_snapshot: Cell<Option<Instant>>,
}

impl LiveProgress {
    pub fn new(updates: Sender<Update>, control: Arc<Control>, repaint: egui::Context) -> Self {
        Self {
            updates,
            control,
            repaint,
            last_snapshot: Cell::new(None),
        }
    }

    /// Sends an update (a closed window drops the receiver: the run goes on and saves). The
    /// window redraws within a quarter of a second for iterations, at once for the rest: a
    /// redraw per iteration would take the optimisation's cores on a software adapter.
    pub fn send(&self, update: Update) {
        let iteration = matches!(update, Update::Iteration { .. });
        let _ = self.updates.send(update);
        if iteration {
            self.repaint.request_repaint_after(REDRAW_INTERVAL);
        } else {
            self.repaint.request_repaint();
        }
    }
}

impl Progress for LiveProgress {
    fn input(&self, mesh: &Mesh) {
        self.send(Update::Input(mesh.clone()));
    }

    fn start(&self, label: &str, iterations: usize) {
        self.send(Update::Level {
            label: label.to_string(),
            iterations,
        });
    }

    fn iteration(&self, loss: f64, current: &dyn Fn() -> MeshState) -> Flow {
        let due = self
            .last_snapshot
            .get()
            .is_none_or(|t| t.elapsed() >= SNAPSHOT_INTERVAL);
        if due {
            self.last_snapshot.set(Some(Instant::now()));
        }
        self.send(Update::Iteration {
            loss,
            state: due.then(current),
        });
        self.control.wait_while_paused();
        if self.control.is_stopped() {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }

    fn finish(&self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicBool;
    use std::sync::mpsc::channel;

    fn state() -> MeshState {
        MeshState {
            positions: vec![glam::Vec3::ZERO],
            colors: None,
        }
    }

    /// Pausing blocks the worker inside its iteration until resumed; stopping ends the run
    /// (and wakes a paused one); the first iteration sends a snapshot of the mesh.
    #[test]
    fn pause_blocks_the_worker_and_stop_ends_the_run() {
        let (sender, updates) = channel();
        let control = Arc::new(Control::default());
        let progress = LiveProgress::new(sender, Arc::clone(&control), egui::Context::default());
        control.set_paused(true);
        let returned = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&returned);
        let worker = std::thread::spawn(move || {
            let flows = [
                progress.iteration(0.5, &state),
                progress.iteration(0.4, &state),
            ];
            flag.store(true, Ordering::SeqCst);
            flows
        });
        std::thread::sleep(Duration::from_millis(300));
        assert!(
            !returned.load(Ordering::SeqCst),
            "paused: the iteration waits"
        );
        assert!(matches!(
            updates.recv().unwrap(),
            Update::Iteration { state: Some(_), .. }
        ));
        control.stop();
        let flows = worker.join().unwrap();
        assert_eq!(flows, [Flow::Stop, Flow::Stop]);
        assert!(!control.is_paused());
    }

    #[test]
    fn resuming_lets_the_worker_go_on() {
        let (sender, _updates) = channel();
        let control = Arc::new(Control::default());
        let progress = LiveProgress::new(sender, Arc::clone(&control), egui::Context::default());
        control.set_paused(true);
        let worker = std::thread::spawn(move || progress.iteration(0.5, &state));
        std::thread::sleep(Duration::from_millis(100));
        control.set_paused(false);
        assert_eq!(worker.join().unwrap(), Flow::Continue);
    }
}
