//! The `dmcf` binary (see `dmcf --help`).
fn main() -> std::process::ExitCode {
    match dmcf_train::cli::main() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
