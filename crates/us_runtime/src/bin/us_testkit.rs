//! `us-testkit`: test tools run as their own processes (see `us_runtime::testkit`).

fn main() -> std::process::ExitCode {
    us_runtime::testkit::main()
}
