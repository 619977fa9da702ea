fn main() -> std::process::ExitCode {
    actor::main()
}
