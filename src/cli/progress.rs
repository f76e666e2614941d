//! Progress bars: indicatif on stderr, drawn only when stderr is a terminal and `--quiet` is off. This is
//! the only place that knows indicatif; the library reports through `coldforge::progress::Progress`.

use coldforge::progress::Progress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::RwLock;

/// Draws one bar per task the library starts.
pub struct Bars {
    quiet: bool,
    bar: RwLock<Option<ProgressBar>>,
}

impl Bars {
    /// Bars that draw unless `quiet` (or stderr is not a terminal).
    pub fn new(quiet: bool) -> Bars {
        Bars {
            quiet,
            bar: RwLock::new(None),
        }
    }

    fn with_bar(&self, f: impl FnOnce(&ProgressBar)) {
        if let Some(bar) = self.bar.read().expect("no panic holds it").as_ref() {
            f(bar);
        }
    }

    /// Shows `message` beside the current bar (e.g. the epoch and loss).
    pub fn message(&self, message: String) {
        self.with_bar(|b| b.set_message(message));
    }

    /// Sets the current bar's position (a resumed run starts part-way).
    pub fn set_position(&self, done: u64) {
        self.with_bar(|b| b.set_position(done));
    }
}

impl Progress for Bars {
    fn start(&self, what: &str, total: u64) {
        let target = if self.quiet || !std::io::stderr().is_terminal() {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        };
        let bar = ProgressBar::with_draw_target(Some(total), target);
        bar.set_style(
            ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {per_sec} ETA {eta}")
                .expect("the template is valid")
                .progress_chars("=> "),
        );
        bar.set_message(what.to_string());
        if let Some(old) = self.bar.write().expect("no panic holds it").replace(bar) {
            old.finish_and_clear();
        }
    }

    fn advance(&self, n: u64) {
        self.with_bar(|b| b.inc(n));
    }

    fn finish(&self) {
        if let Some(bar) = self.bar.write().expect("no panic holds it").take() {
            bar.finish_and_clear();
        }
    }
}
