//! `ksi-loc`: reserved binary name. The stage behind it is not built yet; rather than pretend,
//! it says so and exits with status 2.

use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!(
        "ksi-loc: not available yet: the localiser (ksi-loc query <session>/ --map <map>) is tracked in issue #6 (see README, Status)"
    );
    ExitCode::from(2)
}
