//! The one progress-bar look of the suite: `{message} [bar] pos/len UNIT elapsed eta`.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The suite's bar style, counting `unit` (e.g. `frames`, `pairs`); the message (set with
/// `ProgressBar::set_message`) names the stage or month.
pub fn style(unit: &str) -> ProgressStyle {
    let template = format!("{{msg:>12}} [{{bar:30}}] {{pos}}/{{len}} {unit} {{elapsed_precise}} eta {{eta}}");
    ProgressStyle::with_template(&template).unwrap_or_else(|_| ProgressStyle::default_bar()).progress_chars("=> ")
}

/// A bar of `len` steps with the suite's style and `message`, hidden when `show` is false.
pub fn bar(show: bool, len: usize, unit: &str, message: &str) -> ProgressBar {
    // A hidden bar keeps its length, so callers can still read progress from it.
    let pb =
        if show { ProgressBar::new(len as u64) } else { ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::hidden()) };
    pb.set_style(style(unit));
    pb.set_message(message.to_string());
    pb
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bars_count_and_hide() {
        let pb = bar(false, 3, "frames", "march");
        pb.inc(2);
        assert_eq!(pb.position(), 2);
        assert_eq!(pb.length(), Some(3));
        assert!(pb.is_hidden());
        // Braces in the unit would break the template: the fallback style still gives a bar.
        let _ = style("{odd");
    }
}
