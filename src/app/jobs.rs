//! Background jobs (load a log, replay the model, fit, diagnose): one thread each, a progress
//! report the UI reads every frame, a result it polls without blocking, and a cancel token the
//! work's replays look at ([`crate::identify::cancel`]).

use crate::identify::cancel::Token;
use std::sync::mpsc::{Receiver, TryRecvError};
use std::sync::{Arc, Mutex};

/// What a running job last said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Progress {
    /// Fraction done, if known.
    pub fraction: Option<f64>,
    /// What it is doing.
    pub message: String,
}

/// A handle the job writes its progress through (and reads its cancel token from).
#[derive(Debug, Clone, Default)]
pub struct Reporter(Arc<Mutex<Progress>>, Token);

impl Reporter {
    /// The job's cancel token: work run under [`crate::identify::cancel::run`] with it stops
    /// when the job is cancelled.
    pub fn token(&self) -> &Token {
        &self.1
    }

    /// Reports a message and optionally a fraction.
    pub fn report(&self, fraction: Option<f64>, message: impl Into<String>) {
        let p = Progress {
            fraction,
            message: message.into(),
        };
        match self.0.lock() {
            Ok(mut g) => *g = p,
            Err(e) => *e.into_inner() = p,
        }
    }

    fn get(&self) -> Progress {
        match self.0.lock() {
            Ok(g) => g.clone(),
            Err(e) => e.into_inner().clone(),
        }
    }
}

/// A job running on its own thread.
pub struct Job<T> {
    /// What the job is, for the HMI.
    pub title: String,
    rx: Receiver<T>,
    reporter: Reporter,
    /// When it started (the app's clock).
    pub started: std::time::Duration,
}

/// Where a job stands.
pub enum Poll<T> {
    /// Still running.
    Running(Progress),
    /// Finished with a value.
    Done(T),
    /// The job's thread ended without a value (it panicked): the message says so.
    Failed(String),
}

impl<T: Send + 'static> Job<T> {
    /// Starts `work` on a new thread at `now` (the app's clock).
    pub fn spawn(
        title: &str,
        now: std::time::Duration,
        work: impl FnOnce(&Reporter) -> T + Send + 'static,
    ) -> Result<Job<T>, String> {
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let reporter = Reporter::default();
        let r = reporter.clone();
        std::thread::Builder::new()
            .name(format!("crowntwin-job {title}"))
            .spawn(move || {
                let out = work(&r);
                let _ = tx.send(out);
            })
            .map_err(|e| format!("cannot start '{title}': {e}"))?;
        Ok(Job {
            title: title.to_string(),
            rx,
            reporter,
            started: now,
        })
    }

    /// Asks the work to stop (it ends at its next replay step).
    pub fn cancel(&self) {
        self.reporter.1.cancel();
    }

    /// Whether [`Job::cancel`] was called.
    pub fn cancelling(&self) -> bool {
        self.reporter.1.is_cancelled()
    }

    /// What the job last reported (does not look at the result).
    pub fn progress(&self) -> Progress {
        self.reporter.get()
    }

    /// Checks without blocking; a `Done` value is handed out once.
    pub fn poll(&self) -> Poll<T> {
        match self.rx.try_recv() {
            Ok(v) => Poll::Done(v),
            Err(TryRecvError::Empty) => Poll::Running(self.reporter.get()),
            Err(TryRecvError::Disconnected) => Poll::Failed(format!("'{}' stopped unexpectedly", self.title)),
        }
    }

    /// Waits for the result (tests).
    pub fn wait(self, timeout: std::time::Duration) -> Result<T, String> {
        self.rx
            .recv_timeout(timeout)
            .map_err(|e| format!("'{}' did not finish: {e}", self.title))
    }
}
