//! Progress of long work, the same way in every command: an indicatif bar on a terminal, and
//! where stderr is not one (a CI log, a pipe, `2> log`), where indicatif draws nothing, a plain
//! line at each tenth of the work and at the end, so a log still says how far it got and when.

use indicatif::{ProgressBar, ProgressStyle};
use std::cell::Cell;
use std::time::{Duration, Instant};

/// How often a job of unknown length says where it is in a log.
const LOG_EVERY: Duration = Duration::from_secs(5);

pub struct Progress {
    bar: ProgressBar,
    what: String,
    started: Instant,
    /// The last tenth of the work (or, for a spinner, the time) written to the log.
    logged_tenth: Cell<u64>,
    logged_at: Cell<Instant>,
}

impl Progress {
    /// A bar over `len` steps of `what` ("rendering stereo frames").
    pub fn bar(len: u64, what: &str) -> Progress {
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{what} [{{bar:30}}] {{pos}}/{{len}} {{msg}} ({{elapsed}}, eta {{eta}})"
            ))
            .expect("a valid template"),
        );
        Progress::around(bar, what)
    }

    /// A spinner for work of unknown length; [`Progress::tick`] says where it is.
    pub fn spinner(what: &str) -> Progress {
        let bar = ProgressBar::new_spinner();
        bar.set_style(
            ProgressStyle::with_template(&format!("{{spinner}} {what}: {{msg}} [{{elapsed}}]")).expect("valid"),
        );
        Progress::around(bar, what)
    }

    fn around(bar: ProgressBar, what: &str) -> Progress {
        let now = Instant::now();
        Progress { bar, what: what.to_string(), started: now, logged_tenth: Cell::new(0), logged_at: Cell::new(now) }
    }

    fn logging(&self) -> bool {
        self.bar.is_hidden()
    }

    pub fn set_length(&self, len: u64) {
        self.bar.set_length(len);
    }

    /// `pos` steps done; in a log, a line when it passes the next tenth of the work.
    pub fn set_position(&self, pos: u64) {
        self.bar.set_position(pos);
        let len = self.bar.length().unwrap_or(0);
        if self.logging() && len > 0 {
            let tenth = (pos * 10 / len).min(10);
            if tenth > self.logged_tenth.get() {
                self.logged_tenth.set(tenth);
                eprintln!("{}: {pos}/{len} [{:.1} s]", self.what, self.started.elapsed().as_secs_f64());
            }
        }
    }

    /// Back to step 0 for the next round of the same work (a training iteration).
    pub fn restart(&self) {
        self.bar.reset();
        self.logged_tenth.set(0);
    }

    pub fn inc(&self, steps: u64) {
        self.set_position(self.bar.position() + steps);
    }

    /// The bar's message (what step is running); not logged.
    pub fn set_message(&self, msg: String) {
        self.bar.set_message(msg);
    }

    /// The bar's message; a spinner's status, written to a log every few seconds.
    pub fn tick(&self, msg: String) {
        if self.logging() && self.logged_at.get().elapsed() >= LOG_EVERY {
            self.logged_at.set(Instant::now());
            eprintln!("{}: {msg} [{:.1} s]", self.what, self.started.elapsed().as_secs_f64());
        }
        self.bar.set_message(msg);
        self.bar.tick();
    }

    /// A line above the bar (or in the log).
    pub fn println(&self, text: impl AsRef<str>) {
        if self.logging() {
            eprintln!("{}", text.as_ref());
        } else {
            self.bar.println(text);
        }
    }

    /// Clears the bar; in a log, says the work is done and how long it took.
    pub fn finish(self) {
        self.bar.finish_and_clear();
        if self.logging() {
            eprintln!("{}: done in {:.1} s", self.what, self.started.elapsed().as_secs_f64());
        }
    }
}
