//! `ksi-annotate`: reserved binary name. The stage behind it is not built yet; rather than pretend,
//! it says so and exits with status 2.

use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("ksi-annotate: not available yet: the egui annotator is tracked in issue #5 (see README, Status)");
    ExitCode::from(2)
}
