//! SocketCAN source and CAN signal decoding.
