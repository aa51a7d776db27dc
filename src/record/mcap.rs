//! Crash-safe, rotating MCAP recorder and reader for springride recordings.
