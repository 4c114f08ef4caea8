//! The `culdesac` binary: everything lives in the library; the command line
//! is [`culdesac::cli`].

fn main() -> std::process::ExitCode {
    culdesac::cli::main()
}
