//! Stopping a long identification (a fit, a diagnosis) from outside, within a replay step.
//!
//! Every fit, candidate and discovery search spends its time in [`super::replay::simulate`],
//! which calls [`check`] as it steps. [`run`] runs a piece of work on a thread pool of its own
//! whose threads (and the caller's) carry a [`Token`]; once the token is raised, the next
//! [`check`] on any of them unwinds the work with [`Cancelled`] (by `resume_unwind`, so no
//! panic message is printed) and [`run`] returns `Err(Cancelled)`. Work run outside [`run`]
//! carries no token, and [`check`] costs it one thread-local read.

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Raised to stop the work a [`run`] is doing.
#[derive(Debug, Clone, Default)]
pub struct Token(Arc<AtomicBool>);

impl Token {
    /// A token not raised.
    pub fn new() -> Token {
        Token::default()
    }

    /// Asks the work to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether [`Token::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// The work was stopped by its token.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cancelled")]
pub struct Cancelled;

thread_local! {
    static CURRENT: RefCell<Option<Token>> = const { RefCell::new(None) };
}

/// Unwinds the work with [`Cancelled`] when the token this thread carries is raised.
#[inline]
pub fn check() {
    let raised = CURRENT.with(|c| c.borrow().as_ref().is_some_and(Token::is_cancelled));
    if raised {
        std::panic::resume_unwind(Box::new(Cancelled));
    }
}

/// Runs `work` on a pool of `threads` threads (0: as many as rayon's default) that carry
/// `token`; `Err(Cancelled)` when the token stopped it. A panic of the work that is not a
/// cancellation goes on unwinding.
pub fn run<R: Send>(token: &Token, threads: usize, work: impl FnOnce() -> R + Send) -> Result<R, Cancelled> {
    let t = token.clone();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("crowntwin-work-{i}"))
        .start_handler(move |_| CURRENT.with(|c| *c.borrow_mut() = Some(t.clone())))
        .build();
    let body = || {
        let prev = CURRENT.with(|c| c.replace(Some(token.clone())));
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match &pool {
            Ok(p) => p.install(work),
            // No pool (threads exhausted): the work on this thread alone, still stoppable.
            Err(_) => work(),
        }));
        CURRENT.with(|c| *c.borrow_mut() = prev);
        r
    };
    match body() {
        Ok(r) => Ok(r),
        Err(e) if e.is::<Cancelled>() => Err(Cancelled),
        Err(e) => std::panic::resume_unwind(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn a_raised_token_stops_every_thread_of_the_work() {
        let token = Token::new();
        let t = token.clone();
        let r = run(&token, 2, move || {
            (0..64u64)
                .into_par_iter()
                .map(|i| {
                    if i == 3 {
                        t.cancel();
                    }
                    for _ in 0..1000 {
                        check();
                        std::thread::yield_now();
                    }
                    i
                })
                .sum::<u64>()
        });
        assert_eq!(r, Err(Cancelled));
    }

    #[test]
    fn work_not_cancelled_returns_its_value_and_check_outside_is_inert() {
        let token = Token::new();
        let r = run(&token, 2, || {
            (0..100u64)
                .into_par_iter()
                .map(|i| {
                    check();
                    i
                })
                .sum::<u64>()
        });
        assert_eq!(r, Ok(4950));
        // Outside a run nothing carries a token.
        token.cancel();
        check();
    }
}
