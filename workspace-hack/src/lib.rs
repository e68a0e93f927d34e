//! No code: this crate's dependencies give every build the features that the README's workspace build
//! resolves (see its `Cargo.toml`), so that `cargo run -p` reuses that build instead of recompiling the
//! burn stack.
