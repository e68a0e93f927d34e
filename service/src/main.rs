//! `cofinet-service`: the registration daemon. See `cofinet-service --help`.

fn main() -> std::process::ExitCode {
    cofinet_daemon::cli::main()
}
