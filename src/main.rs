//! The `dmcf` binary (see `dmcf --help`).
fn main() -> std::process::ExitCode {
    restore_sigpipe();
    match dmcf_train::cli::main() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Rust ignores SIGPIPE, so `println!` into a closed pipe (`dmcf inspect DIR | head`) panics.
/// A command-line tool should end quietly there, as `cat` or `ls` do: the default action.
fn restore_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first thing in `main`, before any other thread exists; SIG_DFL is a valid
    // disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
