fn main() -> std::process::ExitCode {
    annotator::main()
}
