//! `cofinet-client`: register two point clouds with the cofinet service. See `cofinet-client --help`.

fn main() -> std::process::ExitCode {
    cofinet_ipc_client::cli::main()
}
