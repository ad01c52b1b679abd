//! Closed-pipe handling for the command-line binaries.
//!
//! Rust ignores SIGPIPE, so `println!` into a pipe whose reader went away (`ksi data stats ... |
//! head -1`) panics with "failed printing to stdout: Broken pipe" and exit code 101. A reader
//! that stops reading is not an error of ours: [`exit_quietly_on_broken_pipe`] turns exactly that
//! panic into a quiet exit with status 0 and leaves every other panic to the previous hook.

/// Installs a panic hook that exits quietly (status 0, no message) when the panic comes from
/// writing to a closed stdout/stderr pipe; other panics go to the hook installed before. Call it
/// first thing in `main`.
pub fn exit_quietly_on_broken_pipe() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if is_broken_pipe(panic_text(info.payload())) {
            std::process::exit(0);
        }
        previous(info);
    }));
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> &str {
    payload.downcast_ref::<&str>().copied().or_else(|| payload.downcast_ref::<String>().map(String::as_str)).unwrap_or("")
}

/// Whether a panic message is the standard library's report of a write to a closed pipe.
pub fn is_broken_pipe(message: &str) -> bool {
    message.starts_with("failed printing to std") && message.contains("Broken pipe")
        || message.contains(&std::io::Error::from(std::io::ErrorKind::BrokenPipe).to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recognises_the_std_message_only() {
        assert!(is_broken_pipe("failed printing to stdout: Broken pipe (os error 32)"));
        assert!(!is_broken_pipe("index out of bounds"));
    }
}
