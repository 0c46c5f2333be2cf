//! Progress on a terminal, silence elsewhere: indicatif hides its bars when stderr is not a
//! terminal, and `CI` set in the environment hides them too.

use beamscope_model::continuation::{BranchPoint, ContinuationObserver, ContinuationSettings};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub fn interactive() -> bool {
    std::env::var_os("CI").is_none()
}

/// A spinner that shows where a continuation is.
pub struct ContinuationProgress {
    bar: ProgressBar,
    label: String,
}

impl ContinuationProgress {
    pub fn new(label: &str) -> Self {
        let bar = ProgressBar::new_spinner();
        if !interactive() {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        bar.set_style(
            ProgressStyle::with_template("{spinner} {prefix} {msg} [{elapsed}]").unwrap(),
        );
        bar.set_prefix(label.to_string());
        ContinuationProgress {
            bar,
            label: label.to_string(),
        }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl ContinuationObserver for ContinuationProgress {
    fn point(&mut self, index: usize, p: &BranchPoint, s: &ContinuationSettings) {
        self.bar.set_message(format!(
            "point {index}: {} = {:.5} (to {:.5}), w_d = {:.4}{}",
            s.parameter.name(),
            p.parameter_value,
            s.end,
            p.peaks.w_d,
            if p.stable { "" } else { " unstable" }
        ));
        self.bar.tick();
    }

    fn rejected(&mut self, value: f64, step: f64, reason: &str) {
        self.bar.set_message(format!(
            "{}: step {step:.2e} at {value:.5} rejected: {reason}",
            self.label
        ));
    }
}

/// A spinner with a message, hidden off a terminal.
pub fn spinner(prefix: &str) -> ProgressBar {
    let bar = ProgressBar::new_spinner();
    if !interactive() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(ProgressStyle::with_template("{spinner} {prefix} {msg} [{elapsed}]").unwrap());
    bar.set_prefix(prefix.to_string());
    bar
}

/// A bar over `n` items, hidden off a terminal.
pub fn bar(prefix: &str, n: usize, unit: &str) -> ProgressBar {
    let bar = ProgressBar::new(n as u64);
    if !interactive() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{prefix}} [{{bar:30}}] {{pos}}/{{len}} {unit} {{msg}} ETA {{eta}}"
        ))
        .unwrap(),
    );
    bar.set_prefix(prefix.to_string());
    bar
}
