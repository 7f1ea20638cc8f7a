//! The `atppnet` binary: everything lives in the library (`atppnet::cli`).

fn main() -> std::process::ExitCode {
    atppnet::cli::main()
}
