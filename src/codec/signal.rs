//! CAN signal extraction with DBC bit numbering — the one extractor used for inline config
//! signals and DBC-defined signals alike.
//!
//! Bit numbering (Vector DBC convention): bit `b` of the payload is bit `b % 8` (0 = LSB) of
//! byte `b / 8`.
//!
//! * **Intel / little endian** (`@1`): `start_bit` is the signal's least significant bit; the
//!   signal occupies payload bits `start_bit .. start_bit + length`, i.e. the payload read as a
//!   little-endian integer, shifted right by `start_bit`.
//! * **Motorola / big endian** (`@0`): `start_bit` is the signal's *most* significant bit; going
//!   towards the LSB the bit number decreases inside a byte and continues at bit 7 of the next
//!   byte (`b → b - 1`, or `b → b + 15` when `b % 8 == 0`). Equivalently, with the big-endian
//!   "linear" position `l = 8·(b/8) + 7 - b%8`, the signal is the payload read as a big-endian
//!   integer over linear bits `l(start_bit) .. l(start_bit) + length`.
//!
//! Physical value (DBC `SG_` definition): `phys = raw · factor + offset`, `raw` two's-complement
//! sign-extended from `length` bits when the signal is signed (`-`), or — for float signals
//! (`SIG_VALTYPE_ … : 1;` / `: 2;`) — the field's 32 or 64 bits read as an IEEE 754 binary32 /
//! binary64 number (in the same bit order as an integer of that byte order), as cantools does.
//!
//! Multiplexing: a [`MuxCondition`] holds a multiplexer's bit field and the raw values that
//! select a signal; a signal is in a frame only when every condition of its chain holds.

use serde::{Deserialize, Serialize};

/// Byte order of a CAN signal (DBC `@1` = little endian / Intel, `@0` = big endian / Motorola).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ByteOrder {
    LittleEndian,
    BigEndian,
}

/// Why a bit field or signal definition was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SignalError {
    #[error("signal length {length} bits is outside 1..=64")]
    Length { length: u32 },
    #[error(
        "signal (start_bit {start_bit}, length {length}, {order:?}) does not fit in {max_bytes} payload bytes"
    )]
    DoesNotFit {
        start_bit: u32,
        length: u32,
        order: ByteOrder,
        max_bytes: usize,
    },
    #[error("signal {field} must be finite and non-zero, got {value}")]
    Factor { field: &'static str, value: f64 },
    #[error("signal offset must be finite, got {value}")]
    Offset { value: f64 },
    #[error("a {value_type:?} signal must be {need} bits long, not {length}")]
    FloatLength {
        value_type: ValueType,
        need: u32,
        length: u32,
    },
    #[error("signal range [{min}|{max}] is not an interval of finite numbers")]
    Range { min: f64, max: f64 },
}

/// How a signal's raw bits are read (DBC `SIG_VALTYPE_`: 0, 1, 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueType {
    /// Two's-complement or unsigned integer (the `+`/`-` of the `SG_`).
    #[default]
    Integer,
    /// IEEE 754 binary32 (32 bits).
    Float32,
    /// IEEE 754 binary64 (64 bits).
    Float64,
}

/// Largest CAN FD payload, bytes.
pub const CANFD_MAX_LEN: usize = 64;
/// Largest classic CAN payload, bytes.
pub const CAN_MAX_LEN: usize = 8;

/// Position of a raw integer inside a CAN payload: start bit, length, byte order, signedness.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BitField {
    start_bit: u32,
    length: u32,
    order: ByteOrder,
    signed: bool,
    /// Payload bytes the frame must have for the field to be present.
    min_len: usize,
    /// First payload byte the field touches.
    first_byte: usize,
    /// Right shift applied after assembling the touched bytes.
    shift: u32,
}

impl BitField {
    /// A bit field that must fit inside `max_bytes` payload bytes (8 classic, 64 FD).
    pub fn new(
        start_bit: u32,
        length: u32,
        order: ByteOrder,
        signed: bool,
        max_bytes: usize,
    ) -> Result<Self, SignalError> {
        if !(1..=64).contains(&length) {
            return Err(SignalError::Length { length });
        }
        let does_not_fit = SignalError::DoesNotFit {
            start_bit,
            length,
            order,
            max_bytes,
        };
        let total_bits = max_bytes as u32 * 8;
        if start_bit >= total_bits {
            return Err(does_not_fit);
        }
        let (first_byte, last_bit, shift) = match order {
            ByteOrder::LittleEndian => {
                let last = start_bit + length - 1;
                (
                    (start_bit / 8) as usize,
                    last,
                    start_bit % 8, // LSB sits at bit start_bit%8 of the first byte
                )
            }
            ByteOrder::BigEndian => {
                let msb_linear = 8 * (start_bit / 8) + 7 - start_bit % 8;
                let lsb_linear = msb_linear + length - 1;
                // The LSB sits at bit 7 - lsb_linear%8 of the last byte.
                ((msb_linear / 8) as usize, lsb_linear, 7 - lsb_linear % 8)
            }
        };
        if last_bit >= total_bits {
            return Err(does_not_fit);
        }
        Ok(BitField {
            start_bit,
            length,
            order,
            signed,
            min_len: (last_bit / 8) as usize + 1,
            first_byte,
            shift,
        })
    }

    pub fn start_bit(&self) -> u32 {
        self.start_bit
    }
    pub fn length(&self) -> u32 {
        self.length
    }
    pub fn byte_order(&self) -> ByteOrder {
        self.order
    }
    pub fn signed(&self) -> bool {
        self.signed
    }
    /// Payload bytes a frame needs to carry this field (its last touched byte + 1).
    pub fn min_len(&self) -> usize {
        self.min_len
    }

    /// The raw unsigned bits of the field, or `None` when `data` is too short.
    pub fn extract_bits(&self, data: &[u8]) -> Option<u64> {
        let bytes = data.get(self.first_byte..self.min_len)?;
        // At most 9 bytes (64 bits at a non-byte-aligned offset): fits in u128.
        let acc: u128 = match self.order {
            ByteOrder::LittleEndian => bytes
                .iter()
                .rev()
                .fold(0u128, |acc, &b| (acc << 8) | u128::from(b)),
            ByteOrder::BigEndian => bytes
                .iter()
                .fold(0u128, |acc, &b| (acc << 8) | u128::from(b)),
        };
        let mask: u128 = (1u128 << self.length) - 1;
        Some(((acc >> self.shift) & mask) as u64)
    }

    /// The raw value, sign-extended when the field is signed, as `f64`; `None` when `data` is
    /// too short.
    pub fn extract_f64(&self, data: &[u8]) -> Option<f64> {
        let bits = self.extract_bits(data)?;
        Some(if self.signed {
            let unused = 64 - self.length;
            (((bits << unused) as i64) >> unused) as f64
        } else {
            bits as f64
        })
    }
}

/// Identifier of a CAN frame: 11-bit standard or 29-bit extended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FrameId {
    pub id: u32,
    pub extended: bool,
}

impl std::fmt::Display for FrameId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.extended {
            write!(f, "{:08X}x", self.id)
        } else {
            write!(f, "{:03X}", self.id)
        }
    }
}

/// A multiplexer condition: the signal is present only when the multiplexer's raw value (bit
/// field `field`) lies in one of `ranges` (inclusive). A negative raw value (signed
/// multiplexer) selects nothing: DBC multiplexer values are non-negative.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MuxCondition {
    /// The multiplexer signal's name, for messages.
    pub multiplexer: String,
    pub field: BitField,
    pub ranges: Vec<(u64, u64)>,
}

impl MuxCondition {
    /// Does `data` select the signal? `None` when `data` is too short for the multiplexer.
    pub fn selects(&self, data: &[u8]) -> Option<bool> {
        let bits = self.field.extract_bits(data)?;
        let len = self.field.length();
        if self.field.signed() && len < 64 && bits >> (len - 1) & 1 == 1 {
            return Some(false);
        }
        Some(
            self.ranges
                .iter()
                .any(|&(lo, hi)| (lo..=hi).contains(&bits)),
        )
    }
}

/// A physical signal: bit field plus `phys = raw · scale + offset`, converted to SI by
/// `si_per_unit` (e.g. 9.80665 for a signal in g, to get m/s²). `range` is the DBC `[min|max]`
/// (physical units), `None` for `[0|0]` (no range, as cantools reads it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalDecoder {
    pub frame_id: FrameId,
    field: BitField,
    value_type: ValueType,
    scale: f64,
    offset: f64,
    si_per_unit: f64,
    range: Option<(f64, f64)>,
}

impl SignalDecoder {
    pub fn new(
        frame_id: FrameId,
        field: BitField,
        scale: f64,
        offset: f64,
        si_per_unit: f64,
    ) -> Result<Self, SignalError> {
        if !scale.is_finite() || scale == 0.0 {
            return Err(SignalError::Factor {
                field: "scale",
                value: scale,
            });
        }
        if !si_per_unit.is_finite() || si_per_unit == 0.0 {
            return Err(SignalError::Factor {
                field: "unit conversion factor",
                value: si_per_unit,
            });
        }
        if !offset.is_finite() {
            return Err(SignalError::Offset { value: offset });
        }
        Ok(SignalDecoder {
            frame_id,
            field,
            value_type: ValueType::Integer,
            scale,
            offset,
            si_per_unit,
            range: None,
        })
    }

    /// Read the raw bits as `value_type` (a float needs a 32- or 64-bit field).
    pub fn with_value_type(mut self, value_type: ValueType) -> Result<Self, SignalError> {
        let need = match value_type {
            ValueType::Integer => None,
            ValueType::Float32 => Some(32),
            ValueType::Float64 => Some(64),
        };
        if let Some(need) = need {
            if self.field.length() != need {
                return Err(SignalError::FloatLength {
                    value_type,
                    need,
                    length: self.field.length(),
                });
            }
        }
        self.value_type = value_type;
        Ok(self)
    }

    /// Count physical values outside `[min, max]` (see [`Self::out_of_range`]).
    pub fn with_range(mut self, min: f64, max: f64) -> Result<Self, SignalError> {
        if !(min.is_finite() && max.is_finite() && min <= max) {
            return Err(SignalError::Range { min, max });
        }
        self.range = Some((min, max));
        Ok(self)
    }

    pub fn field(&self) -> &BitField {
        &self.field
    }
    pub fn value_type(&self) -> ValueType {
        self.value_type
    }
    pub fn range(&self) -> Option<(f64, f64)> {
        self.range
    }

    /// `raw · scale + offset` in the signal's own unit, or `None` when the payload is too
    /// short.
    pub fn physical(&self, data: &[u8]) -> Option<f64> {
        let raw = match self.value_type {
            ValueType::Integer => self.field.extract_f64(data)?,
            ValueType::Float32 => f64::from(f32::from_bits(self.field.extract_bits(data)? as u32)),
            ValueType::Float64 => f64::from_bits(self.field.extract_bits(data)?),
        };
        Some(raw * self.scale + self.offset)
    }

    /// `physical · si_per_unit`, or `None` when the payload is too short.
    pub fn decode(&self, data: &[u8]) -> Option<f64> {
        Some(self.to_si(self.physical(data)?))
    }

    /// A physical value in SI units.
    pub fn to_si(&self, physical: f64) -> f64 {
        physical * self.si_per_unit
    }

    /// Is the physical value outside the DBC range? With cantools' tolerance (its encoder's
    /// range check): below `min − |scale|·1e-6` or above `max + |scale|·1e-6`.
    pub fn out_of_range(&self, physical: f64) -> bool {
        self.range.is_some_and(|(min, max)| {
            let tol = self.scale.abs() * 1e-6;
            physical < min - tol || physical > max + tol
        })
    }
}

/// Factor from a DBC unit string to m/s², for the units accelerometers use.
pub fn mps2_per_unit(unit: &str) -> Option<f64> {
    match unit.trim() {
        "m/s^2" | "m/s2" | "m/s²" | "mps2" | "m/s/s" => Some(1.0),
        "g" | "G" => Some(9.80665),
        "mg" => Some(9.80665e-3),
        "cm/s^2" | "cm/s2" | "cm/s²" | "Gal" => Some(0.01),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn little_endian_byte_aligned_is_le_integer() {
        let f = BitField::new(8, 16, ByteOrder::LittleEndian, false, 8).unwrap();
        assert_eq!(f.extract_bits(&[0x00, 0x34, 0x12]), Some(0x1234));
        assert_eq!(f.min_len(), 3);
        assert_eq!(f.extract_bits(&[0x00, 0x34]), None);
    }

    #[test]
    fn big_endian_dbc_start_bit_is_msb() {
        // Motorola 16-bit signal with MSB at bit 7 of byte 0 ("7|16@0").
        let f = BitField::new(7, 16, ByteOrder::BigEndian, false, 8).unwrap();
        assert_eq!(f.extract_bits(&[0x12, 0x34]), Some(0x1234));
        // 12-bit Motorola starting at bit 3 of byte 0: bits 3..0 of byte0, then byte1.
        let g = BitField::new(3, 12, ByteOrder::BigEndian, false, 8).unwrap();
        assert_eq!(g.extract_bits(&[0xA5, 0xBC]), Some(0x5BC));
    }

    #[test]
    fn signed_sign_extends() {
        let f = BitField::new(0, 12, ByteOrder::LittleEndian, true, 8).unwrap();
        assert_eq!(f.extract_f64(&[0xFF, 0x0F]), Some(-1.0));
        assert_eq!(f.extract_f64(&[0x00, 0x08]), Some(-2048.0));
        assert_eq!(f.extract_f64(&[0xFF, 0x07]), Some(2047.0));
    }

    #[test]
    fn rejects_fields_outside_payload() {
        assert!(BitField::new(60, 8, ByteOrder::LittleEndian, false, 8).is_err());
        assert!(BitField::new(63, 8, ByteOrder::BigEndian, false, 8).is_ok());
        assert!(BitField::new(0, 8, ByteOrder::BigEndian, false, 8).is_ok()); // 0 -> byte 1
        assert!(BitField::new(56, 16, ByteOrder::BigEndian, false, 8).is_err());
        assert!(BitField::new(0, 0, ByteOrder::BigEndian, false, 8).is_err());
        assert!(BitField::new(0, 65, ByteOrder::BigEndian, false, 8).is_err());
    }
}
