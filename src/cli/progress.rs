//! Progress reporting for long commands: a redrawn bar with ETA on a terminal, plain log lines
//! otherwise (so logs of background runs stay readable).
//!
//! Hand-written on purpose: `indicatif` hides its bar when stderr is not a terminal, where these
//! lines are the log of a background or Slurm run, and would add five crates for 50 lines.

use std::io::IsTerminal;
use std::time::Instant;

/// Progress over `total` units of work, of which `first` were done before this process.
pub struct Progress {
    name: &'static str,
    total: usize,
    first: usize,
    started: Instant,
    tty: bool,
}

impl Progress {
    /// Starts reporting units called `name`; `first` units are already done (a resumed run).
    pub fn new(name: &'static str, total: usize, first: usize) -> Self {
        Self {
            name,
            total,
            first,
            started: Instant::now(),
            tty: std::io::stderr().is_terminal(),
        }
    }

    /// Seconds left at the rate of this process so far, after `done` units.
    pub fn eta_s(&self, done: usize) -> f64 {
        let mine = done.saturating_sub(self.first);
        if mine == 0 {
            return f64::NAN;
        }
        self.started.elapsed().as_secs_f64() / mine as f64 * self.total.saturating_sub(done) as f64
    }

    /// Reports `done` units with a `what` description (e.g. the latest reward).
    pub fn report(&self, done: usize, what: &str) {
        let eta = self.eta_s(done);
        if self.tty {
            let width = 24;
            let filled = (done * width).checked_div(self.total).unwrap_or(width);
            eprint!(
                "\r\x1b[2K[{}{}] {} {done}/{} {what} ETA {eta:.0}s",
                "#".repeat(filled),
                "-".repeat(width - filled),
                self.name,
                self.total
            );
            if done >= self.total {
                eprintln!();
            }
        } else {
            eprintln!("{} {done}/{} {what} ETA {eta:.0}s", self.name, self.total);
        }
    }
}
