//! How the examples end: an error as one line (its message, not a debug dump) and exit code
//! 2, as the `assur` command does.

use std::process::ExitCode;

/// Exit code 0, or the error's one line on stderr and exit code 2; `hint` may reword the
/// message for the example (`|e| e` leaves it as it is).
pub fn report(result: Result<(), Box<dyn std::error::Error>>, hint: fn(String) -> String) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", hint(e.to_string()));
            ExitCode::from(2)
        }
    }
}
