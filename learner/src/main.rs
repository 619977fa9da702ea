fn main() -> std::process::ExitCode {
    learner::main()
}
