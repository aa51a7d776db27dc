//! Replay of recorded files, at pace or as fast as possible.
