//! Serial wire protocol decoder: binary frames and ASCII lines (see docs/protocol.md).
