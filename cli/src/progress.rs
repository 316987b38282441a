//! Progress of long work, on standard error: a bar on a terminal, and
//! otherwise one line every [`LOG_EVERY`] with done/total, rate and time
//! left (a batch node's log sees progress too); nothing with `--quiet`.
//! Shared by threads (`&self` everywhere), so a rayon loop can count.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::Verbosity;

/// How often the log line is printed when standard error is not a terminal.
pub const LOG_EVERY: Duration = Duration::from_secs(10);

/// Progress of one piece of work of `total` steps.
pub struct Progress {
    what: String,
    unit: String,
    total: u64,
    done: AtomicU64,
    kind: Kind,
}

enum Kind {
    Silent,
    Bar(indicatif::ProgressBar),
    Log {
        start: Instant,
        ticker: Mutex<Ticker>,
    },
}

impl Progress {
    /// `what` names the work (`bifurcation`), `unit` its steps (`values`).
    /// A bar when standard error is a terminal, the periodic log otherwise,
    /// nothing when `v.quiet`.
    pub fn new(what: &str, unit: &str, total: u64, v: Verbosity) -> Self {
        let kind = if v.quiet {
            Kind::Silent
        } else if std::io::stderr().is_terminal() {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(&format!(
                    "{what} {{bar:40}} {{pos}}/{{len}} {unit}, {{elapsed}} elapsed, eta {{eta}}"
                ))
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            Kind::Bar(b)
        } else {
            Kind::Log {
                start: Instant::now(),
                ticker: Mutex::new(Ticker::new(LOG_EVERY)),
            }
        };
        Self::with_kind(what, unit, total, kind)
    }

    /// Progress that shows nothing (for callers that need one anyway).
    pub fn silent() -> Self {
        Self::with_kind("", "", 0, Kind::Silent)
    }

    fn with_kind(what: &str, unit: &str, total: u64, kind: Kind) -> Self {
        Self {
            what: what.into(),
            unit: unit.into(),
            total,
            done: AtomicU64::new(0),
            kind,
        }
    }

    /// `n` more steps done.
    pub fn inc(&self, n: u64) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        self.show(done);
    }

    /// `done` steps done in all.
    pub fn set(&self, done: u64) {
        self.done.store(done, Ordering::Relaxed);
        self.show(done);
    }

    fn show(&self, done: u64) {
        match &self.kind {
            Kind::Silent => {}
            Kind::Bar(b) => b.set_position(done),
            Kind::Log { start, ticker } => {
                let elapsed = start.elapsed();
                let due = ticker.lock().map(|mut t| t.due(elapsed)).unwrap_or(false);
                if due {
                    eprintln!(
                        "{}",
                        log_line(&self.what, &self.unit, done, self.total, elapsed)
                    );
                }
            }
        }
    }

    /// The work is over: the bar is cleared; the log, if it printed
    /// anything, ends with a last line.
    pub fn finish(&self) {
        match &self.kind {
            Kind::Silent => {}
            Kind::Bar(b) => b.finish_and_clear(),
            Kind::Log { start, ticker } => {
                let printed = ticker.lock().map(|t| t.printed).unwrap_or(false);
                if printed {
                    let done = self.done.load(Ordering::Relaxed);
                    eprintln!(
                        "{}",
                        log_line(&self.what, &self.unit, done, self.total, start.elapsed())
                    );
                }
            }
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Kind::Bar(b) = &self.kind {
            b.finish_and_clear();
        }
    }
}

/// When the next log line is due, from the time elapsed (passed in, so
/// that the logic is tested without a clock).
#[derive(Debug, Clone)]
pub struct Ticker {
    every: Duration,
    next: Duration,
    /// Whether a line was ever due.
    pub printed: bool,
}

impl Ticker {
    /// A ticker with a line due every `every`, the first at `every`.
    pub fn new(every: Duration) -> Self {
        Self {
            every,
            next: every,
            printed: false,
        }
    }

    /// Whether a line is due at `elapsed`; the next one is then due at the
    /// next multiple of the period (a stall prints one line, not a burst).
    pub fn due(&mut self, elapsed: Duration) -> bool {
        if elapsed < self.next || self.every.is_zero() {
            return false;
        }
        while self.next <= elapsed {
            self.next += self.every;
        }
        self.printed = true;
        true
    }
}

/// `bifurcation: 120/300 values (40%), 3.2 values/s, 37 s elapsed, about 56 s left`.
pub fn log_line(what: &str, unit: &str, done: u64, total: u64, elapsed: Duration) -> String {
    let secs = elapsed.as_secs_f64();
    let rate = if secs > 0.0 { done as f64 / secs } else { 0.0 };
    let pct = if total > 0 {
        format!(" ({:.0}%)", 100.0 * done as f64 / total as f64)
    } else {
        String::new()
    };
    let left = if rate > 0.0 && total > done {
        format!(", about {} left", clock((total - done) as f64 / rate))
    } else {
        String::new()
    };
    format!(
        "{what}: {done}/{total} {unit}{pct}, {} {unit}/s, {} elapsed{left}",
        rate_text(rate),
        clock(secs)
    )
}

fn rate_text(r: f64) -> String {
    if r >= 100.0 {
        format!("{r:.0}")
    } else if r >= 1.0 {
        format!("{r:.1}")
    } else {
        format!("{r:.3}")
    }
}

/// `37 s`, `4 min 05 s`, `2 h 03 min`.
fn clock(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s < 60 {
        format!("{s} s")
    } else if s < 3600 {
        format!("{} min {:02} s", s / 60, s % 60)
    } else {
        format!("{} h {:02} min", s / 3600, (s % 3600) / 60)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_log_is_due_once_per_period_and_a_stall_prints_one_line() {
        let s = Duration::from_secs;
        let mut t = Ticker::new(s(10));
        assert!(!t.due(s(0)));
        assert!(!t.due(s(9)));
        assert!(!t.printed);
        assert!(t.due(s(10)));
        assert!(!t.due(s(15)));
        assert!(t.due(s(21)));
        // A stall of a minute: one line, then the next period.
        assert!(t.due(s(85)));
        assert!(!t.due(s(89)));
        assert!(t.due(s(90)));
        assert!(t.printed);
    }

    #[test]
    fn the_log_line_says_done_total_rate_and_time_left() {
        let l = log_line("bifurcation", "values", 120, 300, Duration::from_secs(40));
        assert_eq!(
            l,
            "bifurcation: 120/300 values (40%), 3.0 values/s, 40 s elapsed, about 1 min 00 s left"
        );
        let l = log_line("scan", "gains", 41, 41, Duration::from_secs(3));
        assert_eq!(l, "scan: 41/41 gains (100%), 13.7 gains/s, 3 s elapsed");
        let l = log_line("scan", "gains", 0, 41, Duration::ZERO);
        assert_eq!(l, "scan: 0/41 gains (0%), 0.000 gains/s, 0 s elapsed");
        let l = log_line("tx", "samples", 480_000, 960_000, Duration::from_secs(7300));
        assert!(
            l.ends_with("2 h 01 min elapsed, about 2 h 01 min left"),
            "{l}"
        );
    }

    #[test]
    fn quiet_progress_counts_without_showing() {
        let p = Progress::new(
            "x",
            "steps",
            3,
            Verbosity {
                quiet: true,
                verbose: false,
            },
        );
        p.inc(2);
        p.set(3);
        assert_eq!(p.done.load(Ordering::Relaxed), 3);
        p.finish();
    }
}
