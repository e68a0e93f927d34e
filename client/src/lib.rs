//! Thin client for the cofinet registration service.
