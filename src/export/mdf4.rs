//! ASAM MDF 4.1 export (the format nCode GlyphWorks, CANape, Dewesoft and `asammdf` read),
//! written with the `mdf4-rs` crate's streaming writer.
//!
//! Layout (one data group per channel group, sorted, little-endian, no compression):
//!
//! * One channel group per input file, named `accel_raw <file stem>`, one record per sample:
//!   - `time` — master channel (channel type 2, sync type 1 = time), f64, unit `s`: the
//!     sample's time exactly as `analyze` uses it ([`Sample::time_s`]: DAQ time µs · 10⁻⁶,
//!     else host monotonic ns · 10⁻⁹);
//!   - `accel_z` — f64, unit `m/s²`: the vertical acceleration, physical value (no conversion);
//!   - `seq` — u64, the sample's sequence number.
//! * One channel group `segment_results`, one record per segment and variant (evaluated segments
//!   only), master `time` = the segment's start on the raw groups' time axis (s), then `end_time`
//!   (s), `segment`, `stiffness_n_per_mm` (N/mm), `damping_ns_per_m` (N·s/m),
//!   `natural_frequency_hz` (Hz), `damping_ratio`, `aw_mps2` (m/s²), `vdv_mps175` (m/s^1.75),
//!   `mtvv_mps2` (m/s²), `cycles`, `damage`, `blocks_to_failure` (blocks), then the suspension
//!   travel: `static_sag_mm` (mm), `deflection_min_mm`, `deflection_max_mm`, `deflection_rms_mm`
//!   (mm, compression positive, as in the JSON) and `bump_stop_contacts` (u64), then where the
//!   car was: `lap` (u64, 0 without a route section), `distance_m` (m), `mean_speed_kmh`
//!   (km/h), `damage_per_km` (1/km), `km_to_failure` (km) — NaN where the JSON has null (no
//!   distance); the section's name is in the JSON only. All f64 but `segment`,
//!   `bump_stop_contacts` and `lap`; every value is the JSON's, bit for bit.
//!
//! The raw groups are streamed to the file as samples arrive (memory bounded); the results group
//! is written after them (a data block must be contiguous, so the two cannot interleave).

use std::path::{Path, PathBuf};

use mdf4_rs::{DataType, DecodedValue, MdfWriter};

use crate::event::Sample;

/// Errors writing an MDF4 file; they name the file.
#[derive(Debug, thiserror::Error)]
pub enum Mdf4Error {
    #[error("{path}: MDF4 writer: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: mdf4_rs::Error,
    },
    #[error("{path}: {message}")]
    Usage { path: PathBuf, message: String },
}

/// One result row of the `segment_results` group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentRow {
    pub start_time_s: f64,
    pub end_time_s: f64,
    pub segment: u64,
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
    pub natural_frequency_hz: f64,
    pub damping_ratio: f64,
    pub aw_mps2: f64,
    pub vdv_mps175: f64,
    pub mtvv_mps2: f64,
    pub cycles: f64,
    pub damage: f64,
    pub blocks_to_failure: f64,
    pub static_sag_mm: f64,
    pub deflection_min_mm: f64,
    pub deflection_max_mm: f64,
    pub deflection_rms_mm: f64,
    pub bump_stop_contacts: u64,
    /// The route section's visit, 0 without one.
    pub lap: u64,
    /// NaN where unknown (as the four after it).
    pub distance_m: f64,
    pub mean_speed_kmh: f64,
    pub damage_per_km: f64,
    pub km_to_failure: f64,
}

/// Channel names and units of `segment_results`, in record order (master first).
pub const RESULT_CHANNELS: [(&str, &str); 23] = [
    ("time", "s"),
    ("end_time", "s"),
    ("segment", ""),
    ("stiffness_n_per_mm", "N/mm"),
    ("damping_ns_per_m", "N·s/m"),
    ("natural_frequency_hz", "Hz"),
    ("damping_ratio", ""),
    ("aw_mps2", "m/s²"),
    ("vdv_mps175", "m/s^1.75"),
    ("mtvv_mps2", "m/s²"),
    ("cycles", ""),
    ("damage", ""),
    ("blocks_to_failure", "blocks"),
    ("static_sag_mm", "mm"),
    ("deflection_min_mm", "mm"),
    ("deflection_max_mm", "mm"),
    ("deflection_rms_mm", "mm"),
    ("bump_stop_contacts", ""),
    ("lap", ""),
    ("distance_m", "m"),
    ("mean_speed_kmh", "km/h"),
    ("damage_per_km", "1/km"),
    ("km_to_failure", "km"),
];

/// The integer channels of `segment_results` (u64); the others are f64.
const RESULT_INTEGER_CHANNELS: [&str; 3] = ["segment", "bump_stop_contacts", "lap"];

/// A streaming MDF4 writer: [`begin_raw`](Self::begin_raw) per input, [`push`](Self::push) per
/// sample, [`end_raw`](Self::end_raw), then [`finish`](Self::finish) with the result rows.
pub struct Mdf4Export {
    path: PathBuf,
    w: MdfWriter<mdf4_rs::writer::FileWriter>,
    open_cg: Option<String>,
    record: [DecodedValue; 3],
}

impl Mdf4Export {
    /// Create the file and write its identification and header blocks.
    pub fn create(path: &Path) -> Result<Self, Mdf4Error> {
        let err = |source| Mdf4Error::Write {
            path: path.to_path_buf(),
            source,
        };
        let p = path.to_str().ok_or_else(|| Mdf4Error::Usage {
            path: path.to_path_buf(),
            message: "the output path must be UTF-8".into(),
        })?;
        let mut w = MdfWriter::new(p).map_err(err)?;
        w.init_mdf_file().map_err(err)?;
        Ok(Mdf4Export {
            path: path.to_path_buf(),
            w,
            open_cg: None,
            record: [
                DecodedValue::Float(0.0),
                DecodedValue::Float(0.0),
                DecodedValue::UnsignedInteger(0),
            ],
        })
    }

    fn err(&self, source: mdf4_rs::Error) -> Mdf4Error {
        Mdf4Error::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Add a channel group (in its own data group) with `channels` (name, unit, type, bits);
    /// the first channel is the time master. Returns the group's id.
    fn add_group(
        &mut self,
        name: &str,
        channels: &[(&str, &str, DataType, u32)],
    ) -> Result<String, mdf4_rs::Error> {
        // Each group in its own data group: the new DG's first CG (`None`), not chained to the
        // previous DG's group.
        let cg = self.w.add_channel_group(None, |_| {})?;
        self.w.set_channel_group_name(&cg, name)?;
        let mut prev: Option<String> = None;
        for (i, &(cn_name, unit, ty, bits)) in channels.iter().enumerate() {
            let cn = self.w.add_channel(&cg, prev.as_deref(), |ch| {
                ch.data_type = ty;
                ch.name = Some(cn_name.to_string());
                ch.bit_count = bits;
            })?;
            if i == 0 {
                self.w.set_time_channel(&cn)?;
            }
            self.w.set_channel_unit(&cn, unit)?;
            prev = Some(cn);
        }
        Ok(cg)
    }

    /// Start the raw channel group of one input, named `accel_raw <label>`.
    pub fn begin_raw(&mut self, label: &str) -> Result<(), Mdf4Error> {
        if self.open_cg.is_some() {
            self.end_raw()?;
        }
        let cg = self
            .add_group(
                &format!("accel_raw {label}"),
                &[
                    ("time", "s", DataType::FloatLE, 64),
                    ("accel_z", "m/s²", DataType::FloatLE, 64),
                    ("seq", "", DataType::UnsignedIntegerLE, 64),
                ],
            )
            .map_err(|e| self.err(e))?;
        self.w
            .start_data_block_for_cg(&cg, 0)
            .map_err(|e| self.err(e))?;
        self.open_cg = Some(cg);
        Ok(())
    }

    /// Append one sample to the open raw group.
    pub fn push(&mut self, s: &Sample) -> Result<(), Mdf4Error> {
        let Some(cg) = self.open_cg.as_deref() else {
            return Err(Mdf4Error::Usage {
                path: self.path.clone(),
                message: "sample pushed before begin_raw".into(),
            });
        };
        self.record[0] = DecodedValue::Float(s.time_s());
        self.record[1] = DecodedValue::Float(s.az_mps2);
        self.record[2] = DecodedValue::UnsignedInteger(s.seq);
        self.w
            .write_record(cg, &self.record)
            .map_err(|source| Mdf4Error::Write {
                path: self.path.clone(),
                source,
            })
    }

    /// Close the open raw group (its data block's size and record count are patched).
    pub fn end_raw(&mut self) -> Result<(), Mdf4Error> {
        if let Some(cg) = self.open_cg.take() {
            self.w.finish_data_block(&cg).map_err(|e| self.err(e))?;
        }
        Ok(())
    }

    /// Write the `segment_results` group and finalise the file.
    pub fn finish(mut self, rows: &[SegmentRow]) -> Result<(), Mdf4Error> {
        self.end_raw()?;
        let channels: Vec<(&str, &str, DataType, u32)> = RESULT_CHANNELS
            .iter()
            .map(|&(n, u)| {
                let integer = RESULT_INTEGER_CHANNELS.contains(&n);
                let t = if integer {
                    DataType::UnsignedIntegerLE
                } else {
                    DataType::FloatLE
                };
                (n, u, t, 64)
            })
            .collect();
        let cg = self
            .add_group("segment_results", &channels)
            .map_err(|e| self.err(e))?;
        self.w
            .start_data_block_for_cg(&cg, 0)
            .map_err(|e| self.err(e))?;
        for r in rows {
            let f = DecodedValue::Float;
            let rec = [
                f(r.start_time_s),
                f(r.end_time_s),
                DecodedValue::UnsignedInteger(r.segment),
                f(r.stiffness_n_per_mm),
                f(r.damping_ns_per_m),
                f(r.natural_frequency_hz),
                f(r.damping_ratio),
                f(r.aw_mps2),
                f(r.vdv_mps175),
                f(r.mtvv_mps2),
                f(r.cycles),
                f(r.damage),
                f(r.blocks_to_failure),
                f(r.static_sag_mm),
                f(r.deflection_min_mm),
                f(r.deflection_max_mm),
                f(r.deflection_rms_mm),
                DecodedValue::UnsignedInteger(r.bump_stop_contacts),
                DecodedValue::UnsignedInteger(r.lap),
                f(r.distance_m),
                f(r.mean_speed_kmh),
                f(r.damage_per_km),
                f(r.km_to_failure),
            ];
            self.w.write_record(&cg, &rec).map_err(|e| self.err(e))?;
        }
        self.w.finish_data_block(&cg).map_err(|e| self.err(e))?;
        self.w.finalize().map_err(|e| self.err(e))
    }
}
