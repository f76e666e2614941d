//! Progress on stderr: an indicatif bar when stderr is a terminal, plain lines every few seconds when it
//! is not (a job's log: done/total, rate, ETA), nothing with `--quiet`. This is the only place that
//! knows indicatif; the library reports through `coldforge::progress::Progress`.

use coldforge::progress::Progress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::{Mutex, RwLock};
use std::time::{Duration, Instant};

/// Parses `--progress-every`: seconds, more than zero.
pub fn parse_every(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v > 0.0 && v.is_finite() => Ok(v),
        _ => Err(format!(
            "{s:?} is not a number of seconds above 0 (e.g. 30)"
        )),
    }
}

/// How progress is shown.
#[derive(Debug, Clone, Copy)]
enum Mode {
    Hidden,
    Bar,
    Lines(Duration),
}

/// Reports one task at a time, the way [`Mode`] says.
pub struct Bars {
    mode: Mode,
    bar: RwLock<Option<ProgressBar>>,
    lines: Mutex<Option<Lines>>,
}

/// The plain-line state of the current task.
struct Lines {
    what: String,
    total: u64,
    done: u64,
    start: Instant,
    last: Instant,
    message: String,
}

impl Lines {
    /// The last line of a task that printed lines (a task shorter than the interval stays silent).
    fn finished(&self) {
        if self.last > self.start {
            self.print(true);
        }
    }

    fn print(&self, finished: bool) {
        let secs = self.start.elapsed().as_secs_f64();
        let rate = self.done as f64 / secs.max(1e-9);
        let share = 100.0 * self.done as f64 / self.total.max(1) as f64;
        let tail = if finished && self.done >= self.total {
            format!("done in {}", clock(secs))
        } else if finished {
            // Ended short of the total (an interruption, an error): never "done".
            format!("stopped after {}", clock(secs))
        } else if rate > 0.0 {
            let left = self.total.saturating_sub(self.done) as f64 / rate;
            format!("ETA {}", clock(left))
        } else {
            "ETA unknown".to_string()
        };
        let message = if self.message.is_empty() {
            String::new()
        } else {
            format!(", {}", self.message)
        };
        eprintln!(
            "{}: {}/{} ({share:.1} %), {}/s, {tail}{message}",
            self.what,
            self.done,
            self.total,
            rate_text(rate)
        );
    }
}

/// A rate for people: whole numbers from 100 up, one decimal below.
fn rate_text(rate: f64) -> String {
    if rate >= 100.0 {
        format!("{rate:.0}")
    } else {
        format!("{rate:.1}")
    }
}

/// Seconds as `1h02m03s`, `2m03s` or `3.2s`.
fn clock(secs: f64) -> String {
    let s = secs.round() as u64;
    match s {
        _ if secs < 60.0 => format!("{secs:.1}s"),
        _ if s < 3600 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m{:02}s", s / 3600, s / 60 % 60, s % 60),
    }
}

impl Bars {
    /// Progress that shows unless `quiet`: a bar on a terminal, else a line every `every` seconds.
    pub fn new(quiet: bool, every: f64) -> Bars {
        let mode = if quiet {
            Mode::Hidden
        } else if std::io::stderr().is_terminal() {
            Mode::Bar
        } else {
            Mode::Lines(Duration::from_secs_f64(every))
        };
        Bars {
            mode,
            bar: RwLock::new(None),
            lines: Mutex::new(None),
        }
    }

    fn with_bar(&self, f: impl FnOnce(&ProgressBar)) {
        if let Some(bar) = self.bar.read().expect("no panic holds it").as_ref() {
            f(bar);
        }
    }

    fn with_lines(&self, f: impl FnOnce(&mut Lines)) {
        if let Some(lines) = self.lines.lock().expect("no panic holds it").as_mut() {
            f(lines);
        }
    }

    /// Shows `message` beside the current bar (e.g. the epoch and loss).
    pub fn message(&self, message: String) {
        self.with_lines(|l| l.message.clone_from(&message));
        self.with_bar(|b| b.set_message(message));
    }

    /// Sets the current bar's position (a resumed run starts part-way).
    pub fn set_position(&self, done: u64) {
        self.with_lines(|l| l.done = done);
        self.with_bar(|b| b.set_position(done));
    }
}

impl Progress for Bars {
    fn start(&self, what: &str, total: u64) {
        if let Mode::Lines(_) = self.mode {
            let now = Instant::now();
            let lines = Lines {
                what: what.to_string(),
                total,
                done: 0,
                start: now,
                last: now,
                message: String::new(),
            };
            if let Some(old) = self.lines.lock().expect("no panic holds it").replace(lines) {
                old.finished();
            }
            return;
        }
        let target = match self.mode {
            Mode::Bar => ProgressDrawTarget::stderr(),
            _ => ProgressDrawTarget::hidden(),
        };
        let bar = ProgressBar::with_draw_target(Some(total), target);
        bar.set_style(
            ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {rate} ETA {eta}")
                .expect("the template is valid")
                // A rate as a plain number ("5387/s", "3.2/s"), not indicatif's "5,386.8051/s".
                .with_key(
                    "rate",
                    |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                        let _ = write!(w, "{}/s", rate_text(state.per_sec()));
                    },
                )
                .progress_chars("=> "),
        );
        bar.set_message(what.to_string());
        if let Some(old) = self.bar.write().expect("no panic holds it").replace(bar) {
            old.finish_and_clear();
        }
    }

    fn advance(&self, n: u64) {
        if let Mode::Lines(every) = self.mode {
            self.with_lines(|l| {
                l.done += n;
                if l.last.elapsed() >= every {
                    l.last = Instant::now();
                    l.print(false);
                }
            });
            return;
        }
        self.with_bar(|b| b.inc(n));
    }

    fn finish(&self) {
        if let Some(lines) = self.lines.lock().expect("no panic holds it").take() {
            lines.finished();
        }
        if let Some(bar) = self.bar.write().expect("no panic holds it").take() {
            bar.finish_and_clear();
        }
    }
}
