//! `cofinet-client` for the tests.

fn main() -> std::process::ExitCode {
    cofinet_client::cli::main()
}
