//! The one sample type every source yields and every consumer takes.

/// Default data-time origin of files with no clock of their own — `synth` recordings
/// (`--start`) and replayed CSV files: 2026-01-01T00:00:00Z, in ns since the Unix epoch. Fixed
/// so that files stay reproducible; non-zero so that Foxglove places them on a real date.
pub const DEFAULT_START_NS: i64 = 1_767_225_600_000_000_000;

/// One accelerometer reading from the lower control arm.
///
/// Times: `daq_time_us` is the DAQ's own clock when the device sends one
/// (serial binary/ASCII frames carry it; CAN frames usually do not);
/// `host_time_ns` is host wall-clock (UNIX epoch, ns) at reception — the sample's *data time*,
/// its MCAP `log_time` (`synth`: start epoch + sample time; replays keep the recording's);
/// `mono_time_ns` is host monotonic time (ns since an arbitrary origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Sequence number: from the device where it sends one, else counted by the source.
    pub seq: u64,
    /// DAQ timestamp in µs, where the device sends one.
    pub daq_time_us: Option<u64>,
    /// Host wall clock at reception, ns since the UNIX epoch.
    pub host_time_ns: i64,
    /// Host monotonic clock at reception, ns.
    pub mono_time_ns: u64,
    /// Vertical acceleration, m/s².
    pub az_mps2: f64,
    /// Longitudinal acceleration, m/s², if the sensor has the axis.
    pub ax_mps2: Option<f64>,
    /// Lateral acceleration, m/s², if the sensor has the axis.
    pub ay_mps2: Option<f64>,
}

impl Sample {
    /// A vertical-only sample with the given sequence number and DAQ time.
    pub fn vertical(seq: u64, daq_time_us: Option<u64>, az_mps2: f64) -> Self {
        Sample {
            seq,
            daq_time_us,
            host_time_ns: 0,
            mono_time_ns: 0,
            az_mps2,
            ax_mps2: None,
            ay_mps2: None,
        }
    }

    /// Best time of the sample in seconds: DAQ time if present, else host monotonic time.
    pub fn time_s(&self) -> f64 {
        match self.daq_time_us {
            Some(t) => t as f64 * 1e-6,
            None => self.mono_time_ns as f64 * 1e-9,
        }
    }
}
