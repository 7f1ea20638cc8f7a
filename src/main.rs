//! The `atppnet` binary: everything lives in the library (`atppnet::cli`).

fn main() -> std::process::ExitCode {
    match atppnet::cli::run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
