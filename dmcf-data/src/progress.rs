//! Progress of a long job (`generate`, `train`, `rollout`): a bar when standard error is a
//! terminal, and plain log lines otherwise (under `nohup`, a batch scheduler or CI), at most one
//! every `DMCF_PROGRESS_SECONDS` seconds (default 30) plus one at the end, so that a log shows
//! how far a job got.

use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Seconds between plain progress lines: `DMCF_PROGRESS_SECONDS`, else 30.
pub fn plain_interval() -> Duration {
    let s = std::env::var("DMCF_PROGRESS_SECONDS").ok().and_then(|v| v.trim().parse::<f64>().ok());
    Duration::from_secs_f64(s.filter(|s| s.is_finite() && *s >= 0.0).unwrap_or(30.0))
}

/// A progress display: a bar, plain lines, or nothing.
pub struct Progress {
    bar: Option<ProgressBar>,
    plain: Option<Mutex<Plain>>,
    /// The first `set_position` is where the job starts: the bar's rate restarts there.
    started: std::sync::Once,
}

struct Plain {
    what: String,
    unit: String,
    len: u64,
    pos: u64,
    /// Where this run started (a resumed job part of the way): the rate counts from here.
    base: Option<u64>,
    msg: String,
    start: Instant,
    last: Option<Instant>,
    every: Duration,
    out: Box<dyn Write + Send>,
}

impl Plain {
    fn line(&mut self) {
        let elapsed = self.start.elapsed().as_secs_f64();
        let pct = if self.len > 0 { 100.0 * self.pos as f64 / self.len as f64 } else { 100.0 };
        let eta = eta(elapsed, self.base.unwrap_or(0), self.pos, self.len)
            .map_or(String::new(), |t| format!(", ETA {}", clock(t)));
        let msg = if self.msg.is_empty() { String::new() } else { format!("; {}", self.msg) };
        let _ = writeln!(
            self.out,
            "{}: {}/{} {} ({pct:.0} %), {} elapsed{eta}{msg}",
            self.what,
            self.pos,
            self.len,
            self.unit,
            clock(elapsed)
        );
        let _ = self.out.flush();
        self.last = Some(Instant::now());
    }

    fn maybe_line(&mut self) {
        if self.last.is_none_or(|t| t.elapsed() >= self.every) {
            self.line();
        }
    }
}

/// Seconds left at `pos` of `len`, `elapsed` seconds after starting at `base`: the rate of this
/// run only, so a resumed job does not count the steps it inherited. `None` before any progress
/// and when done.
fn eta(elapsed: f64, base: u64, pos: u64, len: u64) -> Option<f64> {
    let done = pos.saturating_sub(base);
    (done > 0 && pos < len).then(|| elapsed / done as f64 * (len - pos) as f64)
}

/// `1 h 02 min`, `3 min 05 s`, `12 s`.
fn clock(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    match (s / 3600, s / 60 % 60, s % 60) {
        (0, 0, s) => format!("{s} s"),
        (0, m, s) => format!("{m} min {s:02} s"),
        (h, m, _) => format!("{h} h {m:02} min"),
    }
}

impl Progress {
    /// Progress of `len` `unit`s of `what` (`"train"`, `"steps"`): a bar with `template` on a
    /// terminal, plain lines on standard error otherwise; nothing when `show` is false.
    pub fn new(what: &str, unit: &str, len: u64, show: bool, template: &str) -> Self {
        if !show {
            return Progress { bar: None, plain: None, started: std::sync::Once::new() };
        }
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new(len);
            bar.set_style(ProgressStyle::with_template(template).expect("valid template").progress_chars("=> "));
            Progress { bar: Some(bar), plain: None, started: std::sync::Once::new() }
        } else {
            Self::plain(what, unit, len, plain_interval(), Box::new(std::io::stderr()))
        }
    }

    /// Plain lines to `out`, at most one every `every`.
    pub fn plain(what: &str, unit: &str, len: u64, every: Duration, out: Box<dyn Write + Send>) -> Self {
        let plain = Plain {
            what: what.into(),
            unit: unit.into(),
            len,
            pos: 0,
            base: None,
            msg: String::new(),
            start: Instant::now(),
            last: None,
            every,
            out,
        };
        Progress { bar: None, plain: Some(Mutex::new(plain)), started: std::sync::Once::new() }
    }

    fn with_plain(&self, f: impl FnOnce(&mut Plain)) {
        if let Some(p) = &self.plain {
            f(&mut p.lock().unwrap_or_else(|e| e.into_inner()));
        }
    }

    /// Where the job starts (a resumed one part of the way).
    pub fn set_position(&self, pos: u64) {
        if let Some(b) = &self.bar {
            b.set_position(pos);
            self.started.call_once(|| {
                b.reset_eta();
                b.reset_elapsed();
            });
        }
        self.with_plain(|p| {
            p.pos = pos;
            if p.base.is_none() {
                p.base = Some(pos);
                p.start = Instant::now();
            }
            p.maybe_line();
        });
    }

    /// `n` more done.
    pub fn inc(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
        self.with_plain(|p| {
            p.pos += n;
            p.maybe_line();
        });
    }

    /// The state shown beside the count (the loss, the learning rate).
    pub fn set_message(&self, msg: String) {
        if let Some(b) = &self.bar {
            b.set_message(msg.clone());
        }
        self.with_plain(|p| p.msg = msg);
    }

    /// Done: the bar is cleared; a plain display writes its last line.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        self.with_plain(|p| p.line());
    }

    /// Stopped early (an error, an interrupt): the bar stays as it was; a plain display writes
    /// where it stopped.
    pub fn abandon(&self) {
        if let Some(b) = &self.bar {
            b.abandon();
        }
        self.with_plain(|p| p.line());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A writer the test can read back.
    #[derive(Clone, Default)]
    struct Shared(std::sync::Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn the_eta_counts_only_this_runs_progress() {
        // A run resumed at step 7013 of 15000 that did 45 steps in 30 s: 7942 left at 1.5 per s.
        let t = eta(30.0, 7013, 7058, 15000).unwrap();
        assert!((t - 30.0 / 45.0 * 7942.0).abs() < 1e-9, "{t}");
        assert_eq!(eta(10.0, 0, 5, 10), Some(10.0));
        assert_eq!(eta(10.0, 7013, 7013, 15000), None, "no progress yet");
        assert_eq!(eta(10.0, 0, 10, 10), None, "done");
    }

    #[test]
    fn plain_lines_say_how_far_and_are_rate_limited() {
        let out = Shared::default();
        let p = Progress::plain("train", "steps", 4, Duration::ZERO, Box::new(out.clone()));
        p.set_position(0);
        p.set_message("loss 0.5".into());
        p.inc(1);
        p.inc(3);
        p.finish();
        let text = String::from_utf8(out.0.lock().unwrap().clone()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert!(lines[0].starts_with("train: 0/4 steps (0 %)"), "{text}");
        assert!(lines[1].starts_with("train: 1/4 steps (25 %)") && lines[1].contains("ETA"), "{text}");
        assert!(lines[1].ends_with("; loss 0.5"), "{text}");
        assert!(lines[3].starts_with("train: 4/4 steps (100 %)"), "{text}");

        let out = Shared::default();
        let p = Progress::plain("generate", "scenes", 100, Duration::from_secs(3600), Box::new(out.clone()));
        for _ in 0..100 {
            p.inc(1);
        }
        p.finish();
        let text = String::from_utf8(out.0.lock().unwrap().clone()).unwrap();
        assert_eq!(text.lines().count(), 2, "the first update and the end only: {text}");
    }

    #[test]
    fn clock_reads_as_time() {
        assert_eq!(clock(12.4), "12 s");
        assert_eq!(clock(185.0), "3 min 05 s");
        assert_eq!(clock(3720.0), "1 h 02 min");
    }
}
