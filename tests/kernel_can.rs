//! The SocketCAN tests that need a real kernel vcan interface (all `#[ignore]`d): springride's CAN
//! source and the daemon end to end. A harness of their own because tests/vcan-vm/run copies this
//! one binary into a VM's initramfs and runs it with `--ignored`: it must hold nothing else.
//!
//! One test binary; each area is a module in tests/kernel_can/
//! (`cargo test --test kernel_can <area>::`), named by `#[path]`: a tests/kernel_can/main.rs root would make proptest look for the areas'
//! regressions in tests/proptest-regressions/, not next to each area's file.

#[path = "kernel_can/vcan.rs"]
mod vcan;
#[path = "kernel_can/vcan_daemon.rs"]
mod vcan_daemon;
