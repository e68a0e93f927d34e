//! `cofinet-service` for the tests.

fn main() -> std::process::ExitCode {
    cofinet_daemon::cli::main()
}
