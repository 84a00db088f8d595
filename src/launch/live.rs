//! The live display of `up`: the progress bar with the summary line, and the one way to tell
//! the user something while it is drawn (above the bar, or on stderr when there is none).

use indicatif::{ProgressBar, ProgressStyle};

/// The bar of a run of `steps` steps, or a hidden one (`up --quiet`).
pub fn bar(live: bool, steps: u64) -> ProgressBar {
    if !live {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(steps);
    if let Ok(style) = ProgressStyle::with_template("{bar:25.cyan/blue} {pos}/{len} {msg}") {
        b.set_style(style.progress_chars("=> "));
    }
    b
}

/// Prints `line` above the bar, or on stderr when the bar is hidden.
pub fn say(bar: &ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}
