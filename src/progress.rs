//! Progress of a sweep on stderr: an indicatif bar on a terminal, plain
//! periodic lines otherwise (CI logs, job arrays), nothing with `--quiet`.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How progress is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProgressMode {
    /// A bar when stderr is a terminal, else plain lines.
    Auto,
    /// Nothing.
    Quiet,
}

/// Counts runs done and failed and shows them.
pub struct Progress {
    bar: Option<ProgressBar>,
    lines: Option<Mutex<Instant>>,
    total: u64,
    done: AtomicU64,
    failed: AtomicU64,
    start: Instant,
    label: String,
}

/// Interval between plain progress lines.
const LINE_INTERVAL: Duration = Duration::from_secs(5);

impl Progress {
    /// Progress over `total` runs, labelled (e.g. the sweep and shard).
    pub fn new(total: u64, mode: ProgressMode, label: &str) -> Self {
        let (bar, lines) = match mode {
            ProgressMode::Quiet => (None, None),
            ProgressMode::Auto if std::io::stderr().is_terminal() => {
                let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
                bar.set_style(
                    ProgressStyle::with_template(
                        "{prefix} [{bar:30}] {pos}/{len} runs  {per_sec}  ETA {eta}  {msg}",
                    )
                    .expect("template")
                    .progress_chars("=> "),
                );
                bar.set_prefix(label.to_string());
                bar.set_message("0 failed");
                (Some(bar), None)
            }
            ProgressMode::Auto => (None, Some(Mutex::new(Instant::now()))),
        };
        Self {
            bar,
            lines,
            total,
            done: AtomicU64::new(0),
            failed: AtomicU64::new(0),
            start: Instant::now(),
            label: label.to_string(),
        }
    }

    /// Record `runs` more runs, `failed` of them failed.
    pub fn add(&self, runs: u64, failed: u64) {
        let done = self.done.fetch_add(runs, Ordering::Relaxed) + runs;
        let failed = self.failed.fetch_add(failed, Ordering::Relaxed) + failed;
        if let Some(bar) = &self.bar {
            bar.inc(runs);
            bar.set_message(format!("{failed} failed"));
        }
        if let Some(last) = &self.lines {
            let mut last = last.lock().expect("progress lock");
            if last.elapsed() >= LINE_INTERVAL || done == self.total {
                *last = Instant::now();
                eprintln!("{}", self.line(done, failed));
            }
        }
    }

    fn line(&self, done: u64, failed: u64) -> String {
        let secs = self.start.elapsed().as_secs_f64();
        let rate = if secs > 0.0 { done as f64 / secs } else { 0.0 };
        let eta = if rate > 0.0 {
            (self.total - done) as f64 / rate
        } else {
            f64::NAN
        };
        let pct = if self.total > 0 {
            100.0 * done as f64 / self.total as f64
        } else {
            100.0
        };
        format!(
            "{}: {done}/{} runs ({pct:.0}%), {rate:.0} runs/s, ETA {eta:.0} s, {failed} failed",
            self.label, self.total
        )
    }

    /// Runs done so far and failed so far.
    pub fn counts(&self) -> (u64, u64) {
        (
            self.done.load(Ordering::Relaxed),
            self.failed.load(Ordering::Relaxed),
        )
    }

    /// Remove the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
