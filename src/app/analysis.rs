//! An analysis run over recorded files (moved here from `commands::analyze`).
