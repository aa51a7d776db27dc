//! Serial DAQ source (tokio-serial).
