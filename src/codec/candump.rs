//! candump `-l` logs, sans-IO: bytes to timestamped CAN frames and counted bad lines. The file
//! I/O, the path in messages and the signal decoding are `sources::candump`.
//!
//! A line is `(<sec>.<usec>) <iface> <frame> [R|T]`: classic `123#0011…`, remote `123#R[dlc]`,
//! FD `123##<flags><data>`, error frames `20000004#…` (an eight-digit ID with `CAN_ERR_FLAG`).
//! [`parse_line`] follows `socketcan::dump::Reader::next_record` (socketcan 4.0) rule for rule
//! — the line trimmed of Unicode white space, fields split at single spaces, exactly six
//! fractional timestamp digits, the ID's width (3 or 8 hex digits) picking standard or
//! extended, a fourth field being the direction and further fields ignored — and gives its
//! [`ParseError`]s; `tests/formats/candump_parse.rs` checks it against that reader on random lines.
//!
//! Every line is a record or a bad line (an empty line, too, as in socketcan); decoding goes on
//! after a bad line. Unlike socketcan's reader, a line that is not UTF-8 or longer than
//! [`MAX_LINE_BYTES`] is one bad line (socketcan ends the log at a non-UTF-8 line and splits an
//! over-long one into 64 KiB pieces), so line numbers stay right. Every input byte is counted
//! in [`CandumpByteCounts`].

use std::str::FromStr;

use socketcan::dump::{Direction, ParseError};
use socketcan::frame::{CanDataFrame, CanFdFrame, CanRemoteFrame};
use socketcan::id::FdFlags;
use socketcan::{CanAnyFrame, CanErrorFrame, CanFrame, CanId, EmbeddedFrame};

use super::lines::{LineBuffer, LineStep};

/// Longest line, its `\n` included (socketcan's cap).
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// `CAN_ERR_FLAG` of `linux/can.h`: an error frame's ID.
const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// `CAN_ERR_MASK` of `linux/can.h`: the error class bits of an error frame's ID.
const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;

/// One parsed line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandumpLine<'a> {
    /// Log time, µs since the epoch.
    pub t_us: u64,
    /// Interface name as logged.
    pub device: &'a str,
    pub frame: CanAnyFrame,
    /// `R`/`T` of `candump -x`, when present.
    pub direction: Option<Direction>,
}

/// Hex pairs to bytes (either case), as the `hex` crate's `FromHex for Vec<u8>`.
fn from_hex(s: &str) -> Option<Vec<u8>> {
    fn nibble(c: u8) -> Option<u8> {
        match c {
            b'0'..=b'9' => Some(c - b'0'),
            b'a'..=b'f' => Some(c - b'a' + 10),
            b'A'..=b'F' => Some(c - b'A' + 10),
            _ => None,
        }
    }
    let b = s.as_bytes();
    if b.len() % 2 != 0 {
        return None;
    }
    b.chunks_exact(2)
        .map(|p| Some((nibble(p[0])? << 4) | nibble(p[1])?))
        .collect()
}

/// Parse one line (without its `\n`) as socketcan's candump reader does.
pub fn parse_line(line: &str) -> Result<CandumpLine<'_>, ParseError> {
    let line = line.trim();
    let mut fields = line.split(' ');
    let ts = fields.next().ok_or(ParseError::UnexpectedEndOfLine)?;
    if ts.len() < 3 || !ts.starts_with('(') || !ts.ends_with(')') {
        return Err(ParseError::InvalidTimestamp);
    }
    let ts = &ts[1..ts.len() - 1];
    let t_us = match ts.split_once('.') {
        // candump writes exactly six fractional digits.
        Some((sec, usec)) if usec.len() == 6 => {
            let sec = sec
                .parse::<u64>()
                .map_err(|_| ParseError::InvalidTimestamp)?;
            let usec = usec
                .parse::<u64>()
                .map_err(|_| ParseError::InvalidTimestamp)?;
            sec.checked_mul(1_000_000)
                .and_then(|v| v.checked_add(usec))
                .ok_or(ParseError::InvalidTimestamp)?
        }
        _ => return Err(ParseError::InvalidTimestamp),
    };
    let device = fields.next().ok_or(ParseError::UnexpectedEndOfLine)?;
    let raw = fields.next().ok_or(ParseError::UnexpectedEndOfLine)?;
    let (id_str, data) = raw.split_once('#').ok_or(ParseError::InvalidCanFrame)?;
    // The width of the ID picks standard (3 digits) or extended (8).
    let extended = match id_str.len() {
        3 => false,
        8 => true,
        _ => return Err(ParseError::InvalidCanFrame),
    };
    let raw_id = u32::from_str_radix(id_str, 16).map_err(|_| ParseError::InvalidCanFrame)?;
    let frame = if raw_id & CAN_ERR_FLAG != 0 {
        from_hex(data)
            .and_then(|d| CanErrorFrame::new_error(raw_id & CAN_ERR_MASK, &d).ok())
            .map(CanAnyFrame::Error)
    } else {
        let id = if extended {
            CanId::extended(raw_id)
        } else {
            CanId::standard(raw_id as u16)
        }
        .ok_or(ParseError::InvalidCanFrame)?;
        if let Some(fd) = data.strip_prefix('#') {
            // The flags nibble is kept verbatim (`from_bits_retain`), as can-utils does.
            let flags = fd
                .get(0..1)
                .and_then(|s| u8::from_str_radix(s, 16).ok())
                .map(FdFlags::from_bits_retain)
                .ok_or(ParseError::InvalidCanFrame)?;
            from_hex(&fd[1..])
                .and_then(|d| CanFdFrame::with_flags(id, &d, flags))
                .map(CanAnyFrame::Fd)
        } else if let Some(dlc) = data.strip_prefix('R') {
            // An empty DLC means 0.
            let dlc = if dlc.is_empty() {
                0
            } else {
                usize::from_str_radix(dlc, 16).map_err(|_| ParseError::InvalidCanFrame)?
            };
            CanRemoteFrame::new_remote(id, dlc)
                .map(CanFrame::Remote)
                .map(CanAnyFrame::from)
        } else {
            from_hex(data)
                .and_then(|d| CanDataFrame::new(id, &d))
                .map(CanFrame::Data)
                .map(CanAnyFrame::from)
        }
    }
    .ok_or(ParseError::InvalidCanFrame)?;
    let direction = fields.next().map(Direction::from_str).transpose()?;
    Ok(CandumpLine {
        t_us,
        device,
        frame,
        direction,
    })
}

/// A frame of the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandumpRecord {
    /// 1-based line number.
    pub line: u64,
    /// Log time, µs since the epoch.
    pub t_us: u64,
    pub frame: CanAnyFrame,
}

/// A line that is not a record: its number, the byte offset of its start, and why.
#[derive(Debug, thiserror::Error)]
#[error("line {line}: {source}")]
pub struct CandumpLineError {
    pub line: u64,
    pub offset: u64,
    #[source]
    pub source: ParseError,
}

/// Input bytes by what they were (line ends included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CandumpByteCounts {
    pub records: u64,
    /// Bad lines, over-long ones included.
    pub bad_lines: u64,
}

/// One step of [`CandumpDecoder::poll`].
#[derive(Debug)]
pub enum CandumpStep {
    Record(CandumpRecord),
    /// A bad line, counted; decoding goes on.
    BadLine(CandumpLineError),
    /// Write more input (or finish it).
    NeedData,
    /// All input decoded.
    End,
}

/// The sans-IO candump decoder: feed it with [`CandumpDecoder::space`] +
/// [`CandumpDecoder::commit`] (or [`CandumpDecoder::push`]), end with
/// [`CandumpDecoder::finish`], take steps with [`CandumpDecoder::poll`] until
/// [`CandumpStep::End`].
#[derive(Debug)]
pub struct CandumpDecoder {
    lines: LineBuffer,
    bad_lines: u64,
    counts: CandumpByteCounts,
}

impl Default for CandumpDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl CandumpDecoder {
    pub fn new() -> Self {
        CandumpDecoder {
            lines: LineBuffer::new(MAX_LINE_BYTES),
            bad_lines: 0,
            counts: CandumpByteCounts::default(),
        }
    }

    /// Free room to write input into.
    pub fn space(&mut self) -> &mut [u8] {
        self.lines.space()
    }

    /// `n` bytes were written to the front of [`CandumpDecoder::space`].
    pub fn commit(&mut self, n: usize) {
        self.lines.commit(n);
    }

    /// Copies as much of `data` as fits; returns the number of bytes taken.
    pub fn push(&mut self, data: &[u8]) -> usize {
        self.lines.push(data)
    }

    /// The input has ended.
    pub fn finish(&mut self) {
        self.lines.finish();
    }

    /// Lines taken so far.
    pub fn lines(&self) -> u64 {
        self.lines.lines()
    }

    /// Bad lines so far.
    pub fn bad_lines(&self) -> u64 {
        self.bad_lines
    }

    /// Input bytes given so far.
    pub fn bytes_in(&self) -> u64 {
        self.lines.bytes_in()
    }

    /// Input bytes by what they were.
    pub fn byte_counts(&self) -> CandumpByteCounts {
        CandumpByteCounts {
            bad_lines: self.counts.bad_lines + self.lines.bytes_dropped(),
            ..self.counts
        }
    }

    fn bad(&mut self, line: u64, offset: u64, source: ParseError) -> CandumpStep {
        self.bad_lines += 1;
        CandumpStep::BadLine(CandumpLineError {
            line,
            offset,
            source,
        })
    }

    /// The next record or bad line, or what is needed to go on.
    pub fn poll(&mut self) -> CandumpStep {
        match self.lines.next_line() {
            LineStep::Line(l) => {
                let parsed = match std::str::from_utf8(self.lines.bytes(&l)) {
                    Ok(text) => parse_line(text).map(|p| (p.t_us, p.frame)),
                    Err(_) => Err(ParseError::Io(std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        "stream did not contain valid UTF-8",
                    ))),
                };
                match parsed {
                    Ok((t_us, frame)) => {
                        self.counts.records += l.consumed();
                        CandumpStep::Record(CandumpRecord {
                            line: l.number,
                            t_us,
                            frame,
                        })
                    }
                    Err(e) => {
                        self.counts.bad_lines += l.consumed();
                        self.bad(l.number, l.offset, e)
                    }
                }
            }
            LineStep::TooLong { number, offset } => {
                self.bad(number, offset, ParseError::InvalidCanFrame)
            }
            LineStep::NeedData => CandumpStep::NeedData,
            LineStep::End => CandumpStep::End,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socketcan::Frame;

    #[test]
    fn frames_of_each_kind() {
        let p = parse_line("(1735270496.916858) can0 123#0011 T").unwrap();
        assert_eq!(p.t_us, 1_735_270_496_916_858);
        assert_eq!(p.device, "can0");
        assert_eq!(p.direction, Some(Direction::Transmitted));
        match p.frame {
            CanAnyFrame::Normal(f) => {
                assert_eq!((f.raw_id(), f.data()), (0x123, &[0x00, 0x11][..]));
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            parse_line("(1.000000) can0 00000123##1AABB").unwrap().frame,
            CanAnyFrame::Fd(_)
        ));
        assert!(matches!(
            parse_line("(1.000000) can0 123#R4").unwrap().frame,
            CanAnyFrame::Remote(_)
        ));
        assert!(matches!(
            parse_line("(1.000000) can0 20000004#000C000000000000")
                .unwrap()
                .frame,
            CanAnyFrame::Error(_)
        ));
        for bad in [
            "",
            "(1.00000) can0 123#00",
            "(1.000000) can0 800#00",
            "(1.000000) can0 123#0",
        ] {
            assert!(parse_line(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn bad_lines_are_counted_and_every_byte_accounted() {
        let mut input = b"(1.000000) can0 123#00\n\n\xff\xfe\n".to_vec();
        input.extend(std::iter::repeat_n(b'x', MAX_LINE_BYTES + 10));
        input.extend(b"\n(2.000000) can0 123#01");
        let mut d = CandumpDecoder::new();
        let mut fed = 0;
        let mut got = Vec::new();
        loop {
            match d.poll() {
                CandumpStep::Record(r) => got.push(format!("{} {}", r.line, r.t_us)),
                CandumpStep::BadLine(e) => got.push(format!("bad {} {}", e.line, e.offset)),
                CandumpStep::NeedData if fed == input.len() => d.finish(),
                CandumpStep::NeedData => fed += d.push(&input[fed..(fed + 4096).min(input.len())]),
                CandumpStep::End => break,
            }
        }
        assert_eq!(
            got,
            ["1 1000000", "bad 2 23", "bad 3 24", "bad 4 27", "5 2000000"]
        );
        assert_eq!(d.bad_lines(), 3);
        let c = d.byte_counts();
        assert_eq!(c.records, 23 + 22);
        assert_eq!(c.records + c.bad_lines, input.len() as u64);
    }
}
