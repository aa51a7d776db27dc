//! candump `-l` log replay.
