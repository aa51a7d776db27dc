//! Per-segment streaming evaluation over a sweep of spring stiffnesses.
