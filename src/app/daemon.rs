//! The daemon: sources → recorder, evaluator, live view (moved here from `commands::run`).
