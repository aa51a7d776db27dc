//! Resolving signals by name from a DBC file: [`dbc_syntax`](super::dbc_syntax) reads the
//! file; this module applies cantools' semantics (the reference springride is tested against)
//! and refuses, naming the message and signal, what it could not decode faithfully. Decoding
//! is done by [`super::signal::SignalDecoder`], the same extractor as for
//! inline signals.
//!
//! * **Identifiers**: bit 31 (0x80000000) of the `BO_` ID marks a 29-bit extended ID (the
//!   rest, which must fit in 29 bits); without it the ID is standard and must be ≤ 0x7FF.
//!   cantools refuses a larger one ("Standard frame id … is more than 11 bits"), and so does
//!   springride for the message it decodes — never truncated.
//! * **Multiplexing** (cantools `dbc_loader._load_signals`, Vector DBC file format §8): with
//!   exactly one multiplexer signal (`M` or `mNM`) a signal `mN` is in the frames whose
//!   multiplexer's raw value is `N` (plus any `SG_MUL_VAL_` ranges). With several multiplexers
//!   (extended multiplexing) `SG_MUL_VAL_ <id> <signal> <multiplexer> lo-hi, …;` names each
//!   signal's multiplexer and values; a multiplexer that is itself multiplexed (`mNM`) must be
//!   selected in turn, up to the top one.
//! * **Floats**: `SIG_VALTYPE_ <id> <signal> : 1;` (float32) or `: 2;` (float64).
//! * **Range**: `[min|max]`, none for `[0|0]`.
//! * **CAN FD**: a message longer than 8 bytes, or with `VFrameFormat` `StandardCAN_FD` /
//!   `ExtendedCAN_FD`, needs `fd = true`.
//! * **Malformed `SG_` lines** ([`SkippedSignal`]): left out, as cantools loads such a file;
//!   the message holding one is refused when the config names it (a bad line could be its
//!   multiplexer), the others decode ([`DbcFile::skipped_signals`] lists them for a warning).

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::dbc_syntax::{
    AttrValue, DbcDatabase, DbcEncoding, MessageDef, SignalDef, SkippedSignal, SyntaxError,
};
use super::signal::{
    mps2_per_unit, BitField, FrameId, MuxCondition, SignalDecoder, SignalError, ValueType,
    CANFD_MAX_LEN,
};

/// A DBC file could not be read or did not define what the config names.
#[derive(Debug, thiserror::Error)]
pub enum DbcLoadError {
    #[error("cannot read DBC file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("DBC file {path} is not valid {encoding} at byte offset {byte_offset} (Vector's tools write cp1252: set source.can.dbc_encoding = \"cp1252\")")]
    Encoding {
        path: PathBuf,
        encoding: &'static str,
        byte_offset: usize,
    },
    #[error("cannot parse DBC file {path}: {source}")]
    Parse {
        path: PathBuf,
        #[source]
        source: SyntaxError,
    },
    #[error("DBC file {path} has no message named `{message}`")]
    NoMessage { path: PathBuf, message: String },
    #[error("DBC file {path}: message `{message}` has no signal named `{signal}`")]
    NoSignal {
        path: PathBuf,
        message: String,
        signal: String,
    },
    #[error("DBC file {path}: message `{message}` (line {line}): {why}")]
    Message {
        path: PathBuf,
        message: String,
        line: usize,
        why: String,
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
    #[error("DBC file {path}: message `{message}`, signal `{signal}`: springride cannot decode it faithfully: {why}")]
    Unsupported {
        path: PathBuf,
        message: String,
        signal: String,
        why: String,
    },
}

/// A signal resolved from a DBC file.
#[derive(Debug, Clone, PartialEq)]
pub struct DbcSignal {
    pub decoder: SignalDecoder,
    /// Multiplexer conditions that must all hold for the signal to be in a frame (innermost
    /// first); empty for a plain signal.
    pub selector: Vec<MuxCondition>,
    /// DBC message size, bytes.
    pub size: u64,
    /// The message is CAN FD (`VFrameFormat` `*CAN_FD`).
    pub fd_format: bool,
}

/// The multiplexer selecting a signal and the raw values that select it.
type MuxParent<'a> = Option<(&'a SignalDef, Vec<(u64, u64)>)>;

/// A parsed DBC file.
pub struct DbcFile {
    path: PathBuf,
    db: DbcDatabase,
}

/// cantools' `VFrameFormat` choices when the file defines the attribute as an `INT`.
const VFRAMEFORMAT_CHOICES: [&str; 16] = [
    "StandardCAN",
    "ExtendedCAN",
    "reserved",
    "J1939PG",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "StandardCAN_FD",
    "ExtendedCAN_FD",
];

/// The frame ID a `BO_` ID stands for (see the module docs).
pub fn frame_id_of_raw(raw_id: u32) -> Result<FrameId, String> {
    if raw_id & 0x8000_0000 != 0 {
        let id = raw_id & 0x7FFF_FFFF;
        if id > 0x1FFF_FFFF {
            return Err(format!(
                "extended ID {id:#X} (BO_ {raw_id}) is more than 29 bits"
            ));
        }
        Ok(FrameId { id, extended: true })
    } else if raw_id > 0x7FF {
        Err(format!(
            "ID {raw_id:#X} (BO_ {raw_id}) is above 0x7FF without the extended flag 0x80000000; \
             cantools refuses it too (\"standard frame id is more than 11 bits\"). If it is a \
             29-bit ID, write it as BO_ {}",
            u64::from(raw_id) | 0x8000_0000
        ))
    } else {
        Ok(FrameId {
            id: raw_id,
            extended: false,
        })
    }
}

impl DbcFile {
    /// Read and parse `path`, decoding its text as `encoding`.
    pub fn open(path: &Path, encoding: DbcEncoding) -> Result<Self, DbcLoadError> {
        let bytes = std::fs::read(path).map_err(|source| DbcLoadError::Io {
            path: path.to_owned(),
            source,
        })?;
        let text = encoding
            .decode(&bytes)
            .map_err(|byte_offset| DbcLoadError::Encoding {
                path: path.to_owned(),
                encoding: encoding.name(),
                byte_offset,
            })?;
        Self::parse_as(path, &text, encoding)
    }

    /// Parse DBC text (already decoded); `path` is only used in error messages.
    pub fn parse(path: &Path, text: &str) -> Result<Self, DbcLoadError> {
        Self::parse_as(path, text, DbcEncoding::Utf8)
    }

    fn parse_as(path: &Path, text: &str, encoding: DbcEncoding) -> Result<Self, DbcLoadError> {
        let db = DbcDatabase::parse(text, encoding).map_err(|source| DbcLoadError::Parse {
            path: path.to_owned(),
            source,
        })?;
        Ok(DbcFile {
            path: path.to_owned(),
            db,
        })
    }

    /// The parsed statements.
    pub fn database(&self) -> &DbcDatabase {
        &self.db
    }

    /// The `SG_` lines that did not parse, with their message's name, in file order. A message
    /// with one is refused when the config names it; the caller warns once about the others.
    pub fn skipped_signals(&self) -> impl Iterator<Item = (&str, &SkippedSignal)> {
        self.db
            .messages
            .iter()
            .flat_map(|m| m.skipped.iter().map(move |s| (m.name.as_str(), s)))
    }

    /// The file this was read from (as given).
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn message_err(&self, m: &MessageDef, why: String) -> DbcLoadError {
        DbcLoadError::Message {
            path: self.path.clone(),
            message: m.name.clone(),
            line: m.line,
            why,
        }
    }

    fn unsupported(&self, m: &MessageDef, s: &str, why: String) -> DbcLoadError {
        DbcLoadError::Unsupported {
            path: self.path.clone(),
            message: m.name.clone(),
            signal: s.to_owned(),
            why,
        }
    }

    /// The name cantools gives a message or signal: its `System…LongSymbol` attribute, else
    /// the short name.
    fn long_name<'a>(&'a self, value: Option<&'a AttrValue>, short: &'a str) -> &'a str {
        match value {
            Some(AttrValue::Str(s)) => s,
            _ => short,
        }
    }

    fn message_named(&self, name: &str) -> Result<&MessageDef, DbcLoadError> {
        let found: Vec<&MessageDef> = self
            .db
            .messages
            .iter()
            .filter(|m| {
                m.name == name
                    || self.long_name(
                        self.db
                            .message_attribute(m.raw_id, "SystemMessageLongSymbol"),
                        &m.name,
                    ) == name
            })
            .collect();
        match found[..] {
            [] => Err(DbcLoadError::NoMessage {
                path: self.path.clone(),
                message: name.to_owned(),
            }),
            [m] => match m.skipped.first() {
                None => Ok(m),
                Some(bad) => Err(self.message_err(
                    m,
                    format!(
                        "line {} `{}` could not be read ({}); springride cannot decode this \
                         message faithfully: fix the line",
                        bad.line, bad.text, bad.error.message
                    ),
                )),
            },
            [m, other, ..] => Err(self.message_err(
                m,
                format!(
                    "two messages are named `{name}` (lines {} and {})",
                    m.line, other.line
                ),
            )),
        }
    }

    fn signal_named<'a>(
        &'a self,
        m: &'a MessageDef,
        name: &str,
    ) -> Result<&'a SignalDef, DbcLoadError> {
        let found: Vec<&SignalDef> = m
            .signals
            .iter()
            .filter(|s| {
                s.name == name
                    || self.long_name(
                        self.db
                            .signal_attribute(m.raw_id, &s.name, "SystemSignalLongSymbol"),
                        &s.name,
                    ) == name
            })
            .collect();
        match found[..] {
            [] => Err(DbcLoadError::NoSignal {
                path: self.path.clone(),
                message: m.name.clone(),
                signal: name.to_owned(),
            }),
            [s] => Ok(s),
            [_, other, ..] => Err(self.unsupported(
                m,
                name,
                format!("two signals have this name (second on line {})", other.line),
            )),
        }
    }

    /// The message's frame ID, refusing bad IDs and IDs shared with another message.
    fn frame_id(&self, m: &MessageDef) -> Result<FrameId, DbcLoadError> {
        let id = frame_id_of_raw(m.raw_id).map_err(|why| self.message_err(m, why))?;
        if let Some(other) = self
            .db
            .messages
            .iter()
            .filter(|o| !std::ptr::eq(*o, m))
            .find(|o| frame_id_of_raw(o.raw_id).ok() == Some(id))
        {
            return Err(self.message_err(
                m,
                format!(
                    "message `{}` (line {}) has the same frame ID {id}: its frames could not be told apart",
                    other.name, other.line
                ),
            ));
        }
        Ok(id)
    }

    /// `VFrameFormat` of the message ends in `CAN_FD`.
    fn is_fd_format(&self, m: &MessageDef) -> bool {
        let choice = match self.db.message_attribute(m.raw_id, "VFrameFormat") {
            None => return false,
            Some(AttrValue::Str(s)) => s.clone(),
            Some(AttrValue::Number(n)) => {
                let Ok(i) = n.parse::<usize>() else {
                    return false;
                };
                match self.db.definition("VFrameFormat") {
                    Some(d) if d.type_name == "ENUM" => {
                        d.enum_values.get(i).cloned().unwrap_or_default()
                    }
                    _ => VFRAMEFORMAT_CHOICES
                        .get(i)
                        .map(|s| s.to_string())
                        .unwrap_or_default(),
                }
            }
        };
        choice.ends_with("CAN_FD")
    }

    fn bit_field(&self, m: &MessageDef, sig: &SignalDef) -> Result<BitField, DbcLoadError> {
        let max_bytes = (m.size as usize).clamp(1, CANFD_MAX_LEN);
        BitField::new(
            sig.start_bit,
            sig.length,
            sig.byte_order,
            sig.signed,
            max_bytes,
        )
        .map_err(|source| DbcLoadError::Signal {
            path: self.path.clone(),
            signal: sig.name.clone(),
            source,
        })
    }

    fn value_type(&self, m: &MessageDef, sig: &SignalDef) -> Result<ValueType, DbcLoadError> {
        let entries: Vec<_> = self
            .db
            .value_types
            .iter()
            .filter(|v| v.raw_id == m.raw_id && v.signal == sig.name)
            .collect();
        let Some(last) = entries.last() else {
            return Ok(ValueType::Integer);
        };
        if entries.iter().any(|v| v.value_type != last.value_type) {
            return Err(self.unsupported(
                m,
                &sig.name,
                "SIG_VALTYPE_ gives it two different value types".into(),
            ));
        }
        match last.value_type {
            0 => Ok(ValueType::Integer),
            1 => Ok(ValueType::Float32),
            2 => Ok(ValueType::Float64),
            other => Err(self.unsupported(
                m,
                &sig.name,
                format!(
                    "SIG_VALTYPE_ {other} (line {}) is not 0 (integer), 1 (float32) or 2 (float64)",
                    last.line
                ),
            )),
        }
    }

    /// The multiplexer that selects `sig` and the raw values that do (cantools' rules, with
    /// the cases where cantools and Vector's tools could disagree refused).
    fn parent<'a>(
        &'a self,
        m: &'a MessageDef,
        sig: &SignalDef,
    ) -> Result<MuxParent<'a>, DbcLoadError> {
        let muxers: Vec<&SignalDef> = m
            .signals
            .iter()
            .filter(|s| s.mux.is_multiplexer())
            .collect();
        let entries: Vec<_> = self
            .db
            .mux_values
            .iter()
            .filter(|e| e.raw_id == m.raw_id && e.signal == sig.name)
            .collect();
        let refuse = |why: String| Err(self.unsupported(m, &sig.name, why));
        if let Some(e) = entries
            .iter()
            .find(|e| e.multiplexer != entries[0].multiplexer)
        {
            return refuse(format!(
                "SG_MUL_VAL_ puts it under two multiplexers, `{}` and `{}`",
                entries[0].multiplexer, e.multiplexer
            ));
        }
        let indicator = sig.mux.value();
        if indicator.is_none() && !entries.is_empty() {
            return refuse(format!(
                "SG_MUL_VAL_ (line {}) lists it under `{}` but its SG_ has no mN indicator (cantools then decodes it from every frame)",
                entries[0].line, entries[0].multiplexer
            ));
        }
        let Some(n) = indicator else {
            return Ok(None);
        };
        let extra: Vec<(u64, u64)> = entries.iter().flat_map(|e| e.ranges.clone()).collect();
        match muxers[..] {
            [] => refuse(format!(
                "it has indicator m{n} but the message has no multiplexer (M) signal"
            )),
            [only] if std::ptr::eq(only, sig) => refuse(format!(
                "it is marked m{n}M but no other multiplexer selects it"
            )),
            [only] => {
                if let Some(e) = entries.iter().find(|e| e.multiplexer != only.name) {
                    return refuse(format!(
                        "SG_MUL_VAL_ (line {}) names multiplexer `{}`, the message's multiplexer is `{}`",
                        e.line, e.multiplexer, only.name
                    ));
                }
                let mut ranges = vec![(n, n)];
                ranges.extend(extra);
                Ok(Some((only, ranges)))
            }
            _ => {
                let Some(e) = entries.first() else {
                    return refuse(format!(
                        "the message has {} multiplexers ({}) and no SG_MUL_VAL_ says which one selects it (cantools would decode it from every frame)",
                        muxers.len(),
                        muxers.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(", ")
                    ));
                };
                let Some(parent) = muxers.iter().find(|s| s.name == e.multiplexer) else {
                    return refuse(format!(
                        "SG_MUL_VAL_ (line {}) names `{}`, which is not a multiplexer signal (M or mNM) of the message",
                        e.line, e.multiplexer
                    ));
                };
                if !extra.iter().any(|&(lo, hi)| (lo..=hi).contains(&n)) {
                    return refuse(format!(
                        "its indicator m{n} is not among the SG_MUL_VAL_ values {extra:?} (cantools reads only SG_MUL_VAL_, other tools the indicator)"
                    ));
                }
                Ok(Some((parent, extra)))
            }
        }
    }

    /// The chain of multiplexer conditions selecting `sig`, innermost first.
    fn selector(&self, m: &MessageDef, sig: &SignalDef) -> Result<Vec<MuxCondition>, DbcLoadError> {
        let mut chain = Vec::new();
        let mut seen = HashSet::new();
        let mut cur = sig;
        while let Some((mux, ranges)) = self.parent(m, cur)? {
            if !seen.insert(mux.name.as_str()) || std::ptr::eq(mux, sig) {
                return Err(self.unsupported(
                    m,
                    &sig.name,
                    format!(
                        "its multiplexers select each other in a cycle (at `{}`)",
                        mux.name
                    ),
                ));
            }
            if self.value_type(m, mux)? != ValueType::Integer
                || mux.scale != 1.0
                || mux.offset != 0.0
            {
                return Err(self.unsupported(
                    m,
                    &sig.name,
                    format!(
                        "its multiplexer `{}` is not a plain integer (scale 1, offset 0): cantools compares the scaled value, other tools the raw one",
                        mux.name
                    ),
                ));
            }
            chain.push(MuxCondition {
                multiplexer: mux.name.clone(),
                field: self.bit_field(m, mux)?,
                ranges,
            });
            cur = mux;
        }
        Ok(chain)
    }

    /// The physical signal `message.signal`, converted to m/s²: by `mps2_per_unit` when given,
    /// else from the DBC unit string (`g`, `m/s^2`, ...).
    pub fn signal(
        &self,
        message: &str,
        signal: &str,
        mps2_per_unit_override: Option<f64>,
    ) -> Result<DbcSignal, DbcLoadError> {
        let m = self.message_named(message)?;
        let sig = self.signal_named(m, signal)?;
        let frame_id = self.frame_id(m)?;
        let field = self.bit_field(m, sig)?;
        let si = match mps2_per_unit_override {
            Some(f) => f,
            None => mps2_per_unit(&sig.unit).ok_or_else(|| DbcLoadError::UnknownUnit {
                path: self.path.clone(),
                signal: signal.to_owned(),
                unit: sig.unit.clone(),
            })?,
        };
        let sig_err = |source| DbcLoadError::Signal {
            path: self.path.clone(),
            signal: signal.to_owned(),
            source,
        };
        let mut decoder = SignalDecoder::new(frame_id, field, sig.scale, sig.offset, si)
            .map_err(sig_err)?
            .with_value_type(self.value_type(m, sig)?)
            .map_err(|e| self.unsupported(m, &sig.name, e.to_string()))?;
        if !(sig.min == 0.0 && sig.max == 0.0) {
            decoder = decoder
                .with_range(sig.min, sig.max)
                .map_err(|e| self.unsupported(m, &sig.name, e.to_string()))?;
        }
        Ok(DbcSignal {
            decoder,
            selector: self.selector(m, sig)?,
            size: u64::from(m.size),
            fd_format: self.is_fd_format(m),
        })
    }

    /// The raw bit field of `message.signal` (for counters: the raw integer is the sequence)
    /// and its multiplexer conditions.
    pub fn raw_field(
        &self,
        message: &str,
        signal: &str,
    ) -> Result<(FrameId, BitField, Vec<MuxCondition>), DbcLoadError> {
        let m = self.message_named(message)?;
        let sig = self.signal_named(m, signal)?;
        if self.value_type(m, sig)? != ValueType::Integer {
            return Err(self.unsupported(
                m,
                &sig.name,
                "a float signal cannot be a sequence counter".into(),
            ));
        }
        Ok((
            self.frame_id(m)?,
            self.bit_field(m, sig)?,
            self.selector(m, sig)?,
        ))
    }

    /// Names and frame IDs of the messages other than `message` (those with a valid ID).
    pub fn other_frame_ids(&self, message: &str) -> Vec<(String, FrameId)> {
        let this = self.message_named(message).ok();
        self.db
            .messages
            .iter()
            .filter(|m| !this.is_some_and(|t| std::ptr::eq(t, *m)))
            .filter_map(|m| Some((m.name.clone(), frame_id_of_raw(m.raw_id).ok()?)))
            .collect()
    }

    /// Byte order, start bit, length and unit of `message.signal` as parsed (for tests and
    /// diagnostics).
    pub fn signal_def(&self, message: &str, signal: &str) -> Result<&SignalDef, DbcLoadError> {
        let m = self.message_named(message)?;
        self.signal_named(m, signal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dbc(text: &str) -> DbcFile {
        DbcFile::parse(Path::new("t.dbc"), text).unwrap()
    }

    const MUX: &str = "BO_ 2147483905 M: 8 A\n\
        \x20SG_ S0 M : 0|2@1+ (1,0) [0|3] \"\" A\n\
        \x20SG_ S1 m1M : 2|2@1+ (1,0) [0|3] \"\" A\n\
        \x20SG_ X m0 : 8|16@1- (0.001,0) [-30|30] \"g\" A\n\
        \x20SG_ Y m2 : 8|16@1- (1,0) [0|0] \"g\" A\n\
        SG_MUL_VAL_ 2147483905 S1 S0 1-1;\n\
        SG_MUL_VAL_ 2147483905 X S0 0-0;\n\
        SG_MUL_VAL_ 2147483905 Y S1 2-3;\n";

    #[test]
    fn extended_multiplexing_chain() {
        let f = dbc(MUX);
        let y = f.signal("M", "Y", None).unwrap();
        assert_eq!(
            y.decoder.frame_id,
            FrameId {
                id: 0x101,
                extended: true
            }
        );
        assert_eq!(y.decoder.range(), None); // [0|0]
        let chain: Vec<_> = y
            .selector
            .iter()
            .map(|c| (c.multiplexer.as_str(), c.ranges.clone()))
            .collect();
        assert_eq!(chain, [("S1", vec![(2, 3)]), ("S0", vec![(1, 1)])]);
        // S0 = 1, S1 = 3 -> selected; S1 = 1 or S0 = 0 -> not.
        let sel = |b0: u8| y.selector.iter().all(|c| c.selects(&[b0, 0]).unwrap());
        assert!(sel(0b1101));
        assert!(!sel(0b0101));
        assert!(!sel(0b1100));
        let x = f.signal("M", "X", None).unwrap();
        assert_eq!(x.selector.len(), 1);
        assert_eq!(x.decoder.range(), Some((-30.0, 30.0)));
    }

    #[test]
    fn refusals_name_message_and_signal() {
        let cases = [
            // Several multiplexers, no SG_MUL_VAL_ for Z.
            (format!("{MUX}BO_ 1 N: 8 A\n"), "M", "Z", "no signal named"),
            (
                MUX.replace("SG_MUL_VAL_ 2147483905 X S0 0-0;\n", ""),
                "M",
                "X",
                "no SG_MUL_VAL_ says which one",
            ),
            (
                MUX.replace("X m0 :", "X :"),
                "M",
                "X",
                "has no mN indicator",
            ),
            (
                MUX.replace("Y m2 :", "Y m1 :"),
                "M",
                "Y",
                "not among the SG_MUL_VAL_ values",
            ),
            (
                MUX.replace("S1 m1M : 2|2@1+ (1,0)", "S1 m1M : 2|2@1+ (2,0)"),
                "M",
                "Y",
                "not a plain integer",
            ),
            (
                "BO_ 1 F: 8 A\n SG_ V : 0|16@1- (1,0) [0|0] \"g\" A\nSIG_VALTYPE_ 1 V : 1;\n"
                    .into(),
                "F",
                "V",
                "must be 32 bits",
            ),
            (
                "BO_ 1 F: 8 A\n SG_ V : 0|32@1- (1,0) [0|0] \"g\" A\nSIG_VALTYPE_ 1 V : 3;\n"
                    .into(),
                "F",
                "V",
                "is not 0 (integer)",
            ),
            (
                "BO_ 4660 Big: 8 A\n SG_ V : 0|16@1- (1,0) [0|0] \"g\" A\n".into(),
                "Big",
                "V",
                "above 0x7FF without the extended flag",
            ),
            (
                "BO_ 5 A1: 8 A\n SG_ V : 0|16@1- (1,0) [0|0] \"g\" A\nBO_ 5 A2: 8 A\n".into(),
                "A1",
                "V",
                "same frame ID",
            ),
            (
                "BO_ 1 F: 8 A\n SG_ V : 0|16@1- (1,0) [5|-5] \"g\" A\n".into(),
                "F",
                "V",
                "not an interval",
            ),
        ];
        for (text, message, signal, want) in cases {
            let e = dbc(&text).signal(message, signal, None).unwrap_err();
            let s = e.to_string();
            assert!(s.contains(want), "{s}");
            if !want.contains("no signal named") {
                assert!(s.contains(&format!("`{message}`")), "{s}");
            }
        }
    }

    #[test]
    fn simple_multiplexing_adds_sg_mul_val_ranges_and_fd_format() {
        let f = dbc(
            "BO_ 1536 Fd: 64 A\n SG_ Mux M : 0|8@1+ (1,0) [0|0] \"\" A\n \
             SG_ V m1 : 8|16@1- (1,0) [0|0] \"g\" A\n\
             BA_DEF_ BO_ \"VFrameFormat\" INT 0 15;\nBA_DEF_DEF_ \"VFrameFormat\" 0;\n\
             BA_ \"VFrameFormat\" BO_ 1536 14;\nSG_MUL_VAL_ 1536 V Mux 4-6;\n",
        );
        let v = f.signal("Fd", "V", None).unwrap();
        assert!(v.fd_format);
        assert_eq!(v.size, 64);
        assert_eq!(v.selector[0].ranges, [(1, 1), (4, 6)]);
        assert_eq!(frame_id_of_raw(0x9FFF_FFFF).unwrap().id, 0x1FFF_FFFF);
        assert!(frame_id_of_raw(0xBFFF_FFFF).is_err());
    }
}
