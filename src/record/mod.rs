//! Recording to disk.

pub mod mcap;
