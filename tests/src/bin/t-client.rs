//! `cofinet-client` for the tests.

fn main() -> std::process::ExitCode {
    cofinet_ipc_client::cli::main()
}
