//! The SocketCAN tests that need a real kernel vcan interface (all `#[ignore]`d): springride's CAN
//! source and the daemon end to end. A harness of their own because tests/vcan-vm/run copies this
//! one binary into a VM's initramfs and runs it with `--ignored`: it must hold nothing else.
//!
//! One test binary, one module per area in tests/kernel_can/ (`cargo test --test kernel_can <area>::`).

mod vcan;
mod vcan_daemon;
