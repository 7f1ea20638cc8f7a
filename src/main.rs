fn main() -> std::process::ExitCode {
    atppnet::cli::main()
}
