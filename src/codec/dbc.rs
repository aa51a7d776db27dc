//! Resolving signals by name from a DBC file. `can-dbc` parses the file; decoding is done by
//! [`SignalDecoder`](super::signal::SignalDecoder), the same extractor as for inline signals.

use std::path::{Path, PathBuf};

use super::signal::{
    mps2_per_unit, BitField, ByteOrder, FrameId, SignalDecoder, SignalError, CANFD_MAX_LEN,
};

/// A DBC file could not be read or did not define what the config names.
#[derive(Debug, thiserror::Error)]
pub enum DbcLoadError {
    #[error("cannot read DBC file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot parse DBC file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("DBC file {path} has no message named `{message}`")]
    NoMessage { path: PathBuf, message: String },
    #[error("DBC file {path}: message `{message}` has no signal named `{signal}`")]
    NoSignal {
        path: PathBuf,
        message: String,
        signal: String,
    },
    #[error("DBC file {path}: signal `{signal}` has unit `{unit}` with no known conversion to m/s²; set source.can.mps2_per_unit")]
    UnknownUnit {
        path: PathBuf,
        signal: String,
        unit: String,
    },
    #[error("DBC file {path}: signal `{signal}`: {source}")]
    Signal {
        path: PathBuf,
        signal: String,
        source: SignalError,
    },
}

/// A parsed DBC file.
pub struct DbcFile {
    path: PathBuf,
    dbc: can_dbc::Dbc,
}

impl DbcFile {
    pub fn open(path: &Path) -> Result<Self, DbcLoadError> {
        let text = std::fs::read_to_string(path).map_err(|source| DbcLoadError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// Parse DBC text; `path` is only used in error messages.
    pub fn parse(path: &Path, text: &str) -> Result<Self, DbcLoadError> {
        let dbc = can_dbc::Dbc::try_from(text).map_err(|e| DbcLoadError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        Ok(DbcFile {
            path: path.to_owned(),
            dbc,
        })
    }

    fn find(
        &self,
        message: &str,
        signal: &str,
    ) -> Result<(FrameId, u64, &can_dbc::Signal), DbcLoadError> {
        let msg = self
            .dbc
            .messages
            .iter()
            .find(|m| m.name == message)
            .ok_or_else(|| DbcLoadError::NoMessage {
                path: self.path.clone(),
                message: message.to_owned(),
            })?;
        let sig = msg
            .signals
            .iter()
            .find(|s| s.name == signal)
            .ok_or_else(|| DbcLoadError::NoSignal {
                path: self.path.clone(),
                message: message.to_owned(),
                signal: signal.to_owned(),
            })?;
        let frame_id = match msg.id {
            can_dbc::MessageId::Standard(id) => FrameId {
                id: u32::from(id),
                extended: false,
            },
            can_dbc::MessageId::Extended(id) => FrameId { id, extended: true },
        };
        Ok((frame_id, msg.size, sig))
    }

    fn bit_field(&self, sig: &can_dbc::Signal, size: u64) -> Result<BitField, DbcLoadError> {
        let order = match sig.byte_order {
            can_dbc::ByteOrder::LittleEndian => ByteOrder::LittleEndian,
            can_dbc::ByteOrder::BigEndian => ByteOrder::BigEndian,
        };
        let max_bytes = (size as usize).clamp(1, CANFD_MAX_LEN);
        let err = |source| DbcLoadError::Signal {
            path: self.path.clone(),
            signal: sig.name.clone(),
            source,
        };
        let start_bit = u32::try_from(sig.start_bit).map_err(|_| {
            err(SignalError::DoesNotFit {
                start_bit: u32::MAX,
                length: 0,
                order,
                max_bytes,
            })
        })?;
        let length = u32::try_from(sig.size).unwrap_or(u32::MAX);
        BitField::new(
            start_bit,
            length,
            order,
            sig.value_type == can_dbc::ValueType::Signed,
            max_bytes,
        )
        .map_err(err)
    }

    /// The physical signal `message.signal`, converted to m/s²: by `mps2_per_unit` when given,
    /// else from the DBC unit string (`g`, `m/s^2`, ...). Also returns the DBC message size in
    /// bytes.
    pub fn signal(
        &self,
        message: &str,
        signal: &str,
        mps2_per_unit_override: Option<f64>,
    ) -> Result<(SignalDecoder, u64), DbcLoadError> {
        let (frame_id, size, sig) = self.find(message, signal)?;
        let field = self.bit_field(sig, size)?;
        let si = match mps2_per_unit_override {
            Some(f) => f,
            None => mps2_per_unit(&sig.unit).ok_or_else(|| DbcLoadError::UnknownUnit {
                path: self.path.clone(),
                signal: signal.to_owned(),
                unit: sig.unit.clone(),
            })?,
        };
        let dec =
            SignalDecoder::new(frame_id, field, sig.factor, sig.offset, si).map_err(|source| {
                DbcLoadError::Signal {
                    path: self.path.clone(),
                    signal: signal.to_owned(),
                    source,
                }
            })?;
        Ok((dec, size))
    }

    /// The raw bit field of `message.signal` (for counters: the raw integer is the sequence).
    pub fn raw_field(
        &self,
        message: &str,
        signal: &str,
    ) -> Result<(FrameId, BitField), DbcLoadError> {
        let (frame_id, size, sig) = self.find(message, signal)?;
        Ok((frame_id, self.bit_field(sig, size)?))
    }
}
