fn main() -> std::process::ExitCode {
    dgrasp::cli::main()
}
