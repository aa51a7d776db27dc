//! Splitting a drive into road segments.
