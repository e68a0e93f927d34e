//! Helpers for the multi-process integration tests in `tests/tests/`.
