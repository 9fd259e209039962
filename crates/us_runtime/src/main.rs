//! `us-runtime`: runs, records, renders and inspects ultrasound scanning sessions.

fn main() -> std::process::ExitCode {
    us_runtime::cli::main()
}
