//! Progress for people at a terminal: a spinner with the elapsed time for a
//! stage that takes more than a moment. When stderr is not a terminal (CI,
//! a pipe) nothing is drawn and only the one-line summaries appear.

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::OnceLock;
use std::time::Duration;

/// One set of lines for every spinner, as stages run in parallel.
fn lines() -> &'static MultiProgress {
    static LINES: OnceLock<MultiProgress> = OnceLock::new();
    LINES.get_or_init(MultiProgress::new)
}

/// Prints a finished stage's line above any running spinners; nothing when
/// stderr is not a terminal (the summary goes to stdout anyway).
pub fn live() -> bool {
    std::io::stderr().is_terminal()
}

/// Prints `line` on stderr without garbling the spinners, when [`live`].
pub fn announce(line: &str) {
    if live() {
        lines().suspend(|| eprintln!("{line}"));
    }
}

/// Prints a warning on stderr, always (at a terminal, above the spinners).
pub fn warn(line: &str) {
    if live() {
        lines().suspend(|| eprintln!("{line}"));
    } else {
        eprintln!("{line}");
    }
}

/// A spinner shown while a stage runs; cleared when dropped.
pub struct Spinner(Option<ProgressBar>);

impl Spinner {
    pub fn start(stage: &str) -> Spinner {
        if !std::io::stderr().is_terminal() {
            return Spinner(None);
        }
        let bar = lines().add(ProgressBar::new_spinner());
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} {elapsed}").expect("valid template"),
        );
        bar.set_message(stage.to_owned());
        bar.enable_steady_tick(Duration::from_millis(120));
        Spinner(Some(bar))
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        if let Some(bar) = self.0.take() {
            bar.finish_and_clear();
        }
    }
}

/// A duration as people read it: seconds above one, else milliseconds
/// (three decimals below one, so that microseconds still show).
pub fn format_seconds(s: f64) -> String {
    if s >= 1.0 {
        format!("{s:.2} s")
    } else if s >= 1e-3 {
        format!("{:.1} ms", s * 1e3)
    } else {
        format!("{:.3} ms", s * 1e3)
    }
}
