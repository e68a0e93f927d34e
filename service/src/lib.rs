//! The cofinet registration daemon.
