//! CSV replay: `time_s,accel_mps2` or one column with a sample rate.
