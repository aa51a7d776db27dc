//! NMEA 0183 from a GNSS receiver, sans-IO: bytes to position [`Fix`]es, no-fix epochs and
//! counted bad sentences. The serial port, the clock and the diagnostics are `sources::gps`.
//!
//! Hand-written rather than the `nmea` crate: it is three sentence types, and the decoder must
//! give the byte offset of every bad sentence and account for every input byte (the crate
//! parses one `&str` sentence at a time and needs a new dependency fetched and built).
//!
//! * A sentence is one line `$<talker><type>,<fields>*<hh>` (`\r\n` or `\n`; a `\r` before the
//!   `\n` is dropped). Any talker is read (`GP`, `GN`, `GL`, `GA`, `BD`, …); the types read are
//!   `RMC`, `GGA` and `VTG`; others (`GSA`, `GSV`, `GLL`, proprietary `$P…`, AIS `!…`) are
//!   counted as unsupported once their checksum is right.
//! * The checksum `hh` (two hex digits, either case) is the XOR of every byte between `$` and
//!   `*` (NMEA 0183 §5.3). A sentence **without** a checksum is counted as a bad checksum: the
//!   standard makes it optional only for a few old talkers and sentences (never for RMC since
//!   v2.0), and nothing checks its bytes.
//! * A sentence whose checksum is right but whose fields do not parse (a field of the wrong
//!   form, a latitude beyond 90°, a valid RMC without a position) is unparsable; so is a line
//!   that does not start with `$`/`!` (the partial first line after connecting) or is longer
//!   than [`MAX_LINE_BYTES`]. A blank line is counted as blank.
//!
//! **Epochs.** The sentences of one fix share their UTC time of day (`RMC`, `GGA`; `VTG` has
//! none and joins the open epoch). An epoch is emitted — as a [`Fix`] or a [`NmeaStep::NoFix`] —
//! as soon as both its RMC and GGA have arrived, or else when a sentence of another time
//! arrives, or at [`NmeaDecoder::finish`]; sentences of an epoch already emitted are counted
//! but add nothing. Position from RMC (else GGA); speed over ground from RMC (knots), else VTG
//! (km/h, else knots); track from RMC, else VTG; quality, satellites, HDOP and altitude (MSL)
//! from GGA (without a GGA the quality is RMC's mode: `D` DGPS, `R`/`F` RTK, `E` estimated,
//! else GPS); the date from RMC gives `gps_time_ns` (two-digit years: 80–99 are 1980–1999, the GPS era's start, 00–79 are 2000–2079), without it
//! `gps_time_ns` is `None`. An epoch with RMC status `V` (or mode `N`) or GGA quality 0 is a
//! no-fix epoch, never a fix. `host_time_ns` is the time given by
//! [`NmeaDecoder::set_input_time_ns`] when the epoch's first sentence was decoded.
//!
//! Every byte is counted in [`NmeaByteCounts`]: at the end, its total equals the input's length.

use super::lines::{LineBuffer, LineStep};
use crate::event::{Fix, FixQuality};

/// Longest line, its `\n` included (NMEA allows 82 characters; proprietary sentences run longer).
pub const MAX_LINE_BYTES: usize = 1024;

/// Knots to m/s: 1 kn = 1852 m / 3600 s.
pub const MPS_PER_KNOT: f64 = 1852.0 / 3600.0;

/// Input bytes by what they were (line ends included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NmeaByteCounts {
    /// RMC, GGA and VTG sentences with a right checksum that parsed.
    pub sentences: u64,
    pub bad_checksum: u64,
    pub unparsable: u64,
    /// Sentences of other types (right checksum).
    pub unsupported: u64,
    pub blank: u64,
}

impl NmeaByteCounts {
    /// All bytes counted.
    pub fn total(&self) -> u64 {
        self.sentences + self.bad_checksum + self.unparsable + self.unsupported + self.blank
    }
}

/// Lines by what they were.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NmeaCounts {
    pub sentences: u64,
    pub bad_checksum: u64,
    pub unparsable: u64,
    pub unsupported: u64,
    pub blank: u64,
    pub fixes: u64,
    pub no_fix_epochs: u64,
}

/// Why a line was not a sentence the decoder reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BadSentence {
    /// Checksum missing or wrong.
    Checksum,
    /// Not a sentence, or its fields do not parse.
    Unparsable,
}

/// One step of [`NmeaDecoder::poll`].
#[derive(Debug, Clone, PartialEq)]
pub enum NmeaStep {
    Fix(Box<Fix>),
    /// An epoch without a fix (RMC status `V`, GGA quality 0).
    NoFix {
        /// Byte offset of the sentence that said so.
        offset: u64,
        /// The epoch's UTC time of day, ms.
        time_of_day_ms: u32,
    },
    /// A bad line, counted; decoding goes on.
    Bad {
        kind: BadSentence,
        /// 1-based line number.
        line: u64,
        /// Byte offset of the line's first byte.
        offset: u64,
    },
    /// Write more input (or finish it).
    NeedData,
    /// All input decoded.
    End,
}

/// The XOR checksum of NMEA 0183: of every byte between `$` and `*`.
pub fn checksum(body: &[u8]) -> u8 {
    body.iter().fold(0, |a, b| a ^ b)
}

/// The fields of one epoch gathered so far.
#[derive(Debug, Clone, Default)]
struct Epoch {
    time_of_day_ms: u32,
    host_time_ns: i64,
    /// Days since the Unix epoch (RMC date).
    day: Option<i64>,
    position: Option<(f64, f64)>,
    rmc: bool,
    gga: bool,
    no_fix_at: Option<u64>,
    speed_mps: Option<f64>,
    track_deg: Option<f64>,
    vtg_speed_mps: Option<f64>,
    vtg_track_deg: Option<f64>,
    quality: Option<FixQuality>,
    rmc_quality: Option<FixQuality>,
    satellites: Option<u32>,
    hdop: Option<f64>,
    alt_m: Option<f64>,
}

impl Epoch {
    fn into_step(self) -> NmeaStep {
        if let Some(offset) = self.no_fix_at {
            return NmeaStep::NoFix {
                offset,
                time_of_day_ms: self.time_of_day_ms,
            };
        }
        let Some((lat_deg, lon_deg)) = self.position else {
            // Only a VTG-less, position-less epoch gets here: cannot happen (RMC/GGA without
            // a position are unparsable or no-fix); kept total.
            return NmeaStep::NoFix {
                offset: 0,
                time_of_day_ms: self.time_of_day_ms,
            };
        };
        NmeaStep::Fix(Box::new(Fix {
            host_time_ns: self.host_time_ns,
            gps_time_ns: self
                .day
                .map(|d| d * 86_400_000_000_000 + i64::from(self.time_of_day_ms) * 1_000_000),
            lat_deg,
            lon_deg,
            alt_m: self.alt_m,
            speed_mps: self.speed_mps.or(self.vtg_speed_mps),
            track_deg: self.track_deg.or(self.vtg_track_deg),
            quality: self.quality.or(self.rmc_quality).unwrap_or(FixQuality::Gps),
            satellites: self.satellites,
            hdop: self.hdop,
        }))
    }
}

/// What one parsed sentence says.
#[derive(Debug, Clone, PartialEq)]
enum Sentence {
    Rmc {
        time_of_day_ms: u32,
        /// `None`: status `V` / mode `N`.
        fix: Option<RmcFix>,
    },
    Gga {
        time_of_day_ms: u32,
        fix: Option<GgaFix>,
    },
    Vtg {
        speed_mps: Option<f64>,
        track_deg: Option<f64>,
    },
}

#[derive(Debug, Clone, PartialEq)]
struct RmcFix {
    lat_deg: f64,
    lon_deg: f64,
    speed_mps: Option<f64>,
    track_deg: Option<f64>,
    day: Option<i64>,
    quality: FixQuality,
}

#[derive(Debug, Clone, PartialEq)]
struct GgaFix {
    lat_deg: f64,
    lon_deg: f64,
    quality: FixQuality,
    satellites: Option<u32>,
    hdop: Option<f64>,
    alt_m: Option<f64>,
}

/// What a checked line is.
enum Checked<'a> {
    /// Address (`GPRMC`) and the fields after it.
    Sentence(&'a str, Vec<&'a str>),
    BadChecksum,
    Unparsable,
}

/// Verify the checksum and split the fields.
fn check(line: &[u8]) -> Checked<'_> {
    let Some(&start) = line.first() else {
        return Checked::Unparsable;
    };
    if start != b'$' && start != b'!' {
        return Checked::Unparsable;
    }
    let Some(star) = memchr::memrchr(b'*', line) else {
        return Checked::BadChecksum;
    };
    let hex = &line[star + 1..];
    let given = match (hex.len(), std::str::from_utf8(hex)) {
        (2, Ok(h)) => u8::from_str_radix(h, 16).ok(),
        _ => None,
    };
    let body = &line[1..star];
    if given != Some(checksum(body)) {
        return Checked::BadChecksum;
    }
    let Ok(text) = std::str::from_utf8(body) else {
        return Checked::Unparsable;
    };
    let mut fields = text.split(',');
    let address = fields.next().unwrap_or("");
    Checked::Sentence(address, fields.collect())
}

fn num(s: &str) -> Option<f64> {
    if s.is_empty() {
        return None;
    }
    s.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// An optional number: empty is `None`, a malformed one is an error.
fn opt_num(s: &str) -> Result<Option<f64>, ()> {
    if s.is_empty() {
        Ok(None)
    } else {
        num(s).map(Some).ok_or(())
    }
}

/// `hhmmss[.sss]` → ms of the day.
fn time_of_day_ms(s: &str) -> Option<u32> {
    let b = s.as_bytes();
    if b.len() < 6 || !b[..6].iter().all(u8::is_ascii_digit) {
        return None;
    }
    let d = |i: usize| u32::from(b[i] - b'0');
    let (h, m, sec) = (d(0) * 10 + d(1), d(2) * 10 + d(3), d(4) * 10 + d(5));
    if h > 23 || m > 59 || sec > 60 {
        return None;
    }
    let frac_ms = match &s[6..] {
        "" => 0,
        f => {
            let f = f.strip_prefix('.')?;
            if f.is_empty() || f.len() > 9 || !f.bytes().all(|c| c.is_ascii_digit()) {
                return None;
            }
            (format!("0.{f}").parse::<f64>().ok()? * 1000.0).round() as u32
        }
    };
    Some(((h * 60 + m) * 60 + sec) * 1000 + frac_ms.min(999))
}

/// `ddmmyy` → days since 1970-01-01 (years 1980–2079).
fn date_days(s: &str) -> Option<i64> {
    let b = s.as_bytes();
    if b.len() != 6 || !b.iter().all(u8::is_ascii_digit) {
        return None;
    }
    let d = |i: usize| u32::from(b[i] - b'0') * 10 + u32::from(b[i + 1] - b'0');
    let yy = d(4) as i32;
    let year = if yy >= 80 { 1900 + yy } else { 2000 + yy };
    let date = chrono::NaiveDate::from_ymd_opt(year, d(2), d(0))?;
    Some(i64::from(
        date.signed_duration_since(chrono::NaiveDate::from_ymd_opt(1970, 1, 1)?)
            .num_days() as i32,
    ))
}

/// `ddmm.mmmm`,`N|S` (`dddmm.mmmm`,`E|W` with `max_deg` 180) → signed degrees.
fn angle(value: &str, hemi: &str, max_deg: f64, pos: &str, neg: &str) -> Option<f64> {
    let v = num(value)?;
    if v < 0.0 {
        return None;
    }
    let deg = (v / 100.0).trunc();
    let min = v - deg * 100.0;
    if min >= 60.0 {
        return None;
    }
    let a = deg + min / 60.0;
    if a > max_deg {
        return None;
    }
    match hemi {
        h if h == pos => Some(a),
        h if h == neg => Some(-a),
        _ => None,
    }
}

fn lat_lon(f: &[&str]) -> Option<(f64, f64)> {
    Some((
        angle(f[0], f[1], 90.0, "N", "S")?,
        angle(f[2], f[3], 180.0, "E", "W")?,
    ))
}

/// Parse the fields of a supported sentence; `Ok(None)`: a type that is not read.
fn parse(address: &str, f: &[&str]) -> Result<Option<Sentence>, ()> {
    if address.len() != 5 || address.starts_with('P') || !address.is_ascii() {
        return Ok(None);
    }
    match &address[2..] {
        // RMC: time, status, lat, N/S, lon, E/W, knots, track, date, magvar, E/W[, mode[, nav]]
        "RMC" => {
            if f.len() < 11 {
                return Err(());
            }
            let time_of_day_ms = time_of_day_ms(f[0]).ok_or(())?;
            let mode = f.get(11).copied().unwrap_or("");
            let fix = match (f[1], mode) {
                ("V", _) | (_, "N") => None,
                ("A", _) => {
                    let (lat_deg, lon_deg) = lat_lon(&f[2..6]).ok_or(())?;
                    Some(RmcFix {
                        lat_deg,
                        lon_deg,
                        speed_mps: opt_num(f[6])?.map(|k| k * MPS_PER_KNOT),
                        track_deg: opt_num(f[7])?,
                        day: if f[8].is_empty() {
                            None
                        } else {
                            Some(date_days(f[8]).ok_or(())?)
                        },
                        quality: match mode {
                            "D" => FixQuality::Dgps,
                            "R" => FixQuality::RtkFixed,
                            "F" => FixQuality::RtkFloat,
                            "E" => FixQuality::Estimated,
                            _ => FixQuality::Gps,
                        },
                    })
                }
                _ => return Err(()),
            };
            Ok(Some(Sentence::Rmc {
                time_of_day_ms,
                fix,
            }))
        }
        // GGA: time, lat, N/S, lon, E/W, quality, satellites, HDOP, alt, M, geoid sep, M, …
        "GGA" => {
            if f.len() < 10 {
                return Err(());
            }
            let time_of_day_ms = time_of_day_ms(f[0]).ok_or(())?;
            let q: u32 = f[5].parse().map_err(|_| ())?;
            let quality = match q {
                0 => None,
                2 | 3 => Some(FixQuality::Dgps),
                4 => Some(FixQuality::RtkFixed),
                5 => Some(FixQuality::RtkFloat),
                6 => Some(FixQuality::Estimated),
                // 1 GPS, 7 manual, 8 simulation.
                _ => Some(FixQuality::Gps),
            };
            let fix = match quality {
                None => None,
                Some(quality) => {
                    let (lat_deg, lon_deg) = lat_lon(&f[1..5]).ok_or(())?;
                    Some(GgaFix {
                        lat_deg,
                        lon_deg,
                        quality,
                        satellites: if f[6].is_empty() {
                            None
                        } else {
                            Some(f[6].parse().map_err(|_| ())?)
                        },
                        hdop: opt_num(f[7])?,
                        alt_m: opt_num(f[8])?,
                    })
                }
            };
            Ok(Some(Sentence::Gga {
                time_of_day_ms,
                fix,
            }))
        }
        // VTG: track T, track M, knots N, km/h K[, mode] (NMEA 2.3+), or the old
        // track, track magnetic, knots, km/h.
        "VTG" => {
            let (track, knots, kmh, mode) = if f.get(1) == Some(&"T") {
                if f.len() < 8 {
                    return Err(());
                }
                (f[0], f[4], f[6], f.get(8).copied().unwrap_or(""))
            } else {
                if f.len() < 4 {
                    return Err(());
                }
                (f[0], f[2], f[3], "")
            };
            if mode == "N" {
                return Ok(Some(Sentence::Vtg {
                    speed_mps: None,
                    track_deg: None,
                }));
            }
            let speed_mps = match opt_num(kmh)? {
                Some(k) => Some(k / 3.6),
                None => opt_num(knots)?.map(|k| k * MPS_PER_KNOT),
            };
            Ok(Some(Sentence::Vtg {
                speed_mps,
                track_deg: opt_num(track)?,
            }))
        }
        _ => Ok(None),
    }
}

/// The sans-IO NMEA decoder: feed it with [`NmeaDecoder::push`] (or
/// [`NmeaDecoder::space`] + [`NmeaDecoder::commit`]), end with [`NmeaDecoder::finish`] (a
/// live stream never does), take steps with [`NmeaDecoder::poll`] until
/// [`NmeaStep::NeedData`] / [`NmeaStep::End`].
#[derive(Debug)]
pub struct NmeaDecoder {
    lines: LineBuffer,
    counts: NmeaCounts,
    bytes: NmeaByteCounts,
    input_time_ns: i64,
    /// Input bytes of the line buffers before the last [`NmeaDecoder::reset`].
    lines_base: u64,
    epoch: Option<Epoch>,
    /// The time of day of the last epoch emitted (its late sentences add nothing).
    emitted: Option<u32>,
    /// An epoch completed by the last line, waiting to be returned.
    ready: Option<NmeaStep>,
}

impl Default for NmeaDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl NmeaDecoder {
    pub fn new() -> Self {
        NmeaDecoder {
            lines: LineBuffer::new(MAX_LINE_BYTES),
            counts: NmeaCounts::default(),
            bytes: NmeaByteCounts::default(),
            input_time_ns: 0,
            lines_base: 0,
            epoch: None,
            emitted: None,
            ready: None,
        }
    }

    /// The host time of the input pushed next (ns since the Unix epoch): an epoch's
    /// `host_time_ns` is the value in force when its first sentence is decoded.
    pub fn set_input_time_ns(&mut self, t_ns: i64) {
        self.input_time_ns = t_ns;
    }

    /// Free room to write input into.
    pub fn space(&mut self) -> &mut [u8] {
        self.lines.space()
    }

    /// `n` bytes were written to the front of [`NmeaDecoder::space`].
    pub fn commit(&mut self, n: usize) {
        self.lines.commit(n);
    }

    /// Copies as much of `data` as fits; returns the number of bytes taken.
    pub fn push(&mut self, data: &[u8]) -> usize {
        self.lines.push(data)
    }

    /// The input has ended: the open epoch is emitted.
    pub fn finish(&mut self) {
        self.lines.finish();
    }

    /// A stream was cut (a disconnect): the partial line and the open epoch are dropped, the
    /// counts stay. The dropped partial line's bytes are counted unparsable.
    pub fn reset(&mut self) {
        self.bytes.unparsable += self.lines.bytes_dropped();
        let pending = self.bytes_in() - self.bytes.total();
        if pending > 0 {
            self.bytes.unparsable += pending;
            self.counts.unparsable += 1;
        }
        self.lines_base += self.lines.bytes_in();
        self.lines = LineBuffer::new(MAX_LINE_BYTES);
        self.epoch = None;
        self.ready = None;
    }

    /// Lines by what they were, and epochs emitted.
    pub fn counts(&self) -> NmeaCounts {
        self.counts
    }

    /// Input bytes by what they were.
    pub fn byte_counts(&self) -> NmeaByteCounts {
        NmeaByteCounts {
            unparsable: self.bytes.unparsable + self.lines.bytes_dropped(),
            ..self.bytes
        }
    }

    /// Input bytes given so far.
    pub fn bytes_in(&self) -> u64 {
        self.lines_base + self.lines.bytes_in()
    }

    /// The next fix, no-fix epoch or bad line, or what is needed to go on.
    pub fn poll(&mut self) -> NmeaStep {
        loop {
            if let Some(s) = self.ready.take() {
                return s;
            }
            let l = match self.lines.next_line() {
                LineStep::Line(l) => l,
                LineStep::TooLong { number, offset } => {
                    self.counts.unparsable += 1;
                    return NmeaStep::Bad {
                        kind: BadSentence::Unparsable,
                        line: number,
                        offset: self.lines_base + offset,
                    };
                }
                LineStep::NeedData => return NmeaStep::NeedData,
                LineStep::End => match self.epoch.take() {
                    Some(e) => return self.emit(e),
                    None => return NmeaStep::End,
                },
            };
            let offset = self.lines_base + l.offset;
            let consumed = l.consumed();
            let raw = self.lines.bytes(&l);
            let line = raw.strip_suffix(b"\r").unwrap_or(raw);
            if line.iter().all(u8::is_ascii_whitespace) {
                self.counts.blank += 1;
                self.bytes.blank += consumed;
                continue;
            }
            let parsed = match check(line) {
                Checked::BadChecksum => Err(BadSentence::Checksum),
                Checked::Unparsable => Err(BadSentence::Unparsable),
                Checked::Sentence(address, fields) => {
                    parse(address, &fields).map_err(|()| BadSentence::Unparsable)
                }
            };
            match parsed {
                Err(kind) => {
                    match kind {
                        BadSentence::Checksum => {
                            self.counts.bad_checksum += 1;
                            self.bytes.bad_checksum += consumed;
                        }
                        BadSentence::Unparsable => {
                            self.counts.unparsable += 1;
                            self.bytes.unparsable += consumed;
                        }
                    }
                    return NmeaStep::Bad {
                        kind,
                        line: l.number,
                        offset,
                    };
                }
                Ok(None) => {
                    self.counts.unsupported += 1;
                    self.bytes.unsupported += consumed;
                }
                Ok(Some(s)) => {
                    self.counts.sentences += 1;
                    self.bytes.sentences += consumed;
                    if let Some(step) = self.add(s, offset) {
                        return step;
                    }
                }
            }
        }
    }

    fn emit(&mut self, e: Epoch) -> NmeaStep {
        self.emitted = Some(e.time_of_day_ms);
        let step = e.into_step();
        match step {
            NmeaStep::Fix(_) => self.counts.fixes += 1,
            _ => self.counts.no_fix_epochs += 1,
        }
        step
    }

    /// Adds a sentence to its epoch; returns an epoch it completes or closes.
    fn add(&mut self, s: Sentence, offset: u64) -> Option<NmeaStep> {
        let t = match &s {
            Sentence::Rmc { time_of_day_ms, .. } | Sentence::Gga { time_of_day_ms, .. } => {
                *time_of_day_ms
            }
            Sentence::Vtg {
                speed_mps,
                track_deg,
            } => {
                if let Some(e) = self.epoch.as_mut() {
                    e.vtg_speed_mps = e.vtg_speed_mps.or(*speed_mps);
                    e.vtg_track_deg = e.vtg_track_deg.or(*track_deg);
                }
                return None;
            }
        };
        let mut closed = None;
        if self.epoch.as_ref().is_some_and(|e| e.time_of_day_ms != t) {
            let e = self.epoch.take().expect("checked");
            closed = Some(self.emit(e));
        }
        if self.epoch.is_none() {
            if closed.is_none() && self.emitted == Some(t) {
                // A late sentence of the epoch just emitted.
                return None;
            }
            self.epoch = Some(Epoch {
                time_of_day_ms: t,
                host_time_ns: self.input_time_ns,
                ..Epoch::default()
            });
        }
        let e = self.epoch.as_mut().expect("opened");
        match s {
            Sentence::Rmc { fix, .. } => {
                e.rmc = true;
                match fix {
                    None => e.no_fix_at = e.no_fix_at.or(Some(offset)),
                    Some(r) => {
                        e.position = Some((r.lat_deg, r.lon_deg));
                        e.speed_mps = r.speed_mps;
                        e.track_deg = r.track_deg;
                        e.day = r.day;
                        e.rmc_quality = Some(r.quality);
                    }
                }
            }
            Sentence::Gga { fix, .. } => {
                e.gga = true;
                match fix {
                    None => e.no_fix_at = e.no_fix_at.or(Some(offset)),
                    Some(g) => {
                        if e.position.is_none() {
                            e.position = Some((g.lat_deg, g.lon_deg));
                        }
                        e.quality = Some(g.quality);
                        e.satellites = g.satellites;
                        e.hdop = g.hdop;
                        e.alt_m = g.alt_m;
                    }
                }
            }
            Sentence::Vtg { .. } => unreachable!("handled above"),
        }
        if e.rmc && e.gga {
            let e = self.epoch.take().expect("open");
            let step = self.emit(e);
            match closed {
                None => return Some(step),
                Some(c) => {
                    self.ready = Some(step);
                    return Some(c);
                }
            }
        }
        closed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `$<body>*hh\r\n` with the checksum computed here, byte by byte.
    fn sentence(body: &str) -> String {
        let mut x = 0u8;
        for b in body.bytes() {
            x ^= b;
        }
        format!("${body}*{x:02X}\r\n")
    }

    fn decode(input: &[u8], chunk: usize) -> (Vec<NmeaStep>, NmeaDecoder) {
        let mut d = NmeaDecoder::new();
        let mut fed = 0;
        let mut out = Vec::new();
        loop {
            match d.poll() {
                NmeaStep::NeedData if fed == input.len() => d.finish(),
                NmeaStep::NeedData => fed += d.push(&input[fed..(fed + chunk).min(input.len())]),
                NmeaStep::End => break,
                s => out.push(s),
            }
        }
        (out, d)
    }

    fn fixes(steps: &[NmeaStep]) -> Vec<&Fix> {
        steps
            .iter()
            .filter_map(|s| match s {
                NmeaStep::Fix(f) => Some(&**f),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_textbook_sentences_check_and_combine() {
        // The classic examples of the NMEA FAQ, with their published checksums.
        let input = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n\
                     $GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A\r\n";
        assert_eq!(
            sentence("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
            input.lines().next().unwrap().to_owned() + "\r\n"
        );
        let (steps, d) = decode(input.as_bytes(), 5);
        let f = fixes(&steps);
        assert_eq!(f.len(), 1, "{steps:?}");
        let f = f[0];
        assert!((f.lat_deg - (48.0 + 7.038 / 60.0)).abs() < 1e-12);
        assert!((f.lon_deg - (11.0 + 31.0 / 60.0)).abs() < 1e-12);
        assert!((f.speed_mps.unwrap() - 22.4 * 1852.0 / 3600.0).abs() < 1e-12);
        assert_eq!(f.track_deg, Some(84.4));
        assert_eq!(
            (f.satellites, f.hdop, f.alt_m),
            (Some(8), Some(0.9), Some(545.4))
        );
        assert_eq!(f.quality, FixQuality::Gps);
        // 1994-03-23T12:35:19Z
        assert_eq!(f.gps_time_ns, Some(764_426_119_000_000_000));
        assert_eq!(d.counts().sentences, 2);
        assert_eq!(d.byte_counts().sentences, input.len() as u64);
    }

    #[test]
    fn epochs_bad_sentences_and_every_byte() {
        let mut input = String::new();
        // Partial line from joining mid-stream.
        input.push_str("4.5,M,46.9,M,,*47\r\n");
        // Epoch 1 (u-blox order: RMC, VTG, GGA, GSA): emitted at its GGA.
        input.push_str(&sentence(
            "GNRMC,083559.00,A,4717.11437,N,00833.91522,E,0.004,77.52,091202,,,D",
        ));
        input.push_str(&sentence("GNVTG,77.52,T,,M,0.004,N,0.008,K,D"));
        input.push_str(&sentence(
            "GNGGA,083559.00,4717.11437,N,00833.91522,E,2,08,1.01,499.6,M,48.0,M,,",
        ));
        input.push_str(&sentence(
            "GNGSA,A,3,23,29,07,08,09,18,26,28,,,,,1.94,1.18,1.54",
        ));
        // Epoch 2: a bad checksum on its RMC, so only GGA and VTG: emitted when epoch 3 starts.
        let bad_at = input.len() as u64;
        let mut rmc = sentence("GNRMC,083600.00,A,4717.11500,N,00833.91600,E,10.0,90.0,091202,,,A");
        rmc.replace_range(rmc.len() - 4..rmc.len() - 2, "00");
        input.push_str(&rmc);
        input.push_str(&sentence(
            "GPGGA,083600.00,4717.11500,N,00833.91600,E,1,07,1.2,500.0,M,48.0,M,,",
        ));
        input.push_str(&sentence("GPVTG,90.0,T,,M,19.438,N,36.0,K,A"));
        // No checksum at all.
        let nocheck_at = input.len() as u64;
        input.push_str("$GPGGA,083601.00,4717.116,N,00833.917,E,1,07,1.2,500.0,M,48.0,M,,\r\n");
        input.push_str("\r\n");
        // Epoch 3: no fix (RMC V, GGA 0): one NoFix, no Fix.
        input.push_str(&sentence("GPRMC,083602.00,V,,,,,,,091202,,,N"));
        input.push_str(&sentence("GPGGA,083602.00,,,,,0,00,99.99,,,,,,"));
        // Unparsable: right checksum, latitude minutes ≥ 60.
        let unparsable_at = input.len() as u64;
        input.push_str(&sentence(
            "GPGGA,083603.00,4777.000,N,00833.917,E,1,07,1.2,500.0,M,48.0,M,,",
        ));
        // Epoch 4: RMC only, emitted at the end of the input; a late GGA of epoch 1 adds nothing.
        input.push_str(&sentence(
            "GLRMC,083604.00,A,4717.12000,S,00833.92000,W,1.0,180.0,091202,,,E",
        ));
        input.push_str(&sentence("PUBX,00,083604.00"));
        let (steps, d) = decode(input.as_bytes(), 13);
        let f = fixes(&steps);
        assert_eq!(f.len(), 3, "{steps:?}");
        // Epoch 1: RMC position, speed, date; GGA quality, satellites, HDOP, altitude.
        assert!((f[0].lat_deg - (47.0 + 17.11437 / 60.0)).abs() < 1e-12);
        assert!((f[0].lon_deg - (8.0 + 33.91522 / 60.0)).abs() < 1e-12);
        assert_eq!(f[0].quality, FixQuality::Dgps);
        assert_eq!(
            (f[0].satellites, f[0].hdop, f[0].alt_m),
            (Some(8), Some(1.01), Some(499.6))
        );
        assert_eq!(f[0].gps_time_ns, Some(1_039_422_959_000_000_000));
        // Epoch 2: GGA position, VTG speed (km/h) and track, no date.
        assert!((f[1].speed_mps.unwrap() - 10.0).abs() < 1e-12);
        assert_eq!((f[1].track_deg, f[1].gps_time_ns), (Some(90.0), None));
        assert_eq!(f[1].satellites, Some(7));
        // Epoch 4: southern/western hemisphere, RMC mode E, no GGA.
        assert!(f[2].lat_deg < -47.0 && f[2].lon_deg < -8.0);
        assert_eq!(
            (f[2].quality, f[2].satellites),
            (FixQuality::Estimated, None)
        );
        let no_fix: Vec<&NmeaStep> = steps
            .iter()
            .filter(|s| matches!(s, NmeaStep::NoFix { .. }))
            .collect();
        assert_eq!(no_fix.len(), 1, "one no-fix epoch");
        assert!(
            matches!(no_fix[0], NmeaStep::NoFix { time_of_day_ms, .. } if *time_of_day_ms == 30_962_000)
        );
        let bad: Vec<(BadSentence, u64)> = steps
            .iter()
            .filter_map(|s| match s {
                NmeaStep::Bad { kind, offset, .. } => Some((*kind, *offset)),
                _ => None,
            })
            .collect();
        assert_eq!(
            bad,
            [
                (BadSentence::Unparsable, 0),
                (BadSentence::Checksum, bad_at),
                (BadSentence::Checksum, nocheck_at),
                (BadSentence::Unparsable, unparsable_at),
            ]
        );
        let c = d.counts();
        assert_eq!(
            (
                c.sentences,
                c.bad_checksum,
                c.unparsable,
                c.unsupported,
                c.blank
            ),
            (8, 2, 2, 2, 1)
        );
        assert_eq!((c.fixes, c.no_fix_epochs), (3, 1));
        assert_eq!(
            d.byte_counts().total(),
            input.len() as u64,
            "every byte accounted"
        );
    }

    #[test]
    fn host_time_is_that_of_the_epochs_first_sentence() {
        let mut d = NmeaDecoder::new();
        d.set_input_time_ns(100);
        d.push(sentence("GPGGA,000001,0100.000,N,00200.000,E,1,05,1.0,10.0,M,0.0,M,,").as_bytes());
        assert_eq!(d.poll(), NmeaStep::NeedData);
        d.set_input_time_ns(200);
        d.push(sentence("GPRMC,000001,A,0100.000,N,00200.000,E,0.0,0.0,010126,,,A").as_bytes());
        match d.poll() {
            NmeaStep::Fix(f) => {
                assert_eq!(f.host_time_ns, 100);
                assert_eq!(f.gps_time_ns, Some(1_767_225_601_000_000_000));
            }
            s => panic!("{s:?}"),
        }
        // A cut line at a reset is counted.
        d.push(b"$GPGGA,0000");
        assert_eq!(d.poll(), NmeaStep::NeedData);
        d.reset();
        assert_eq!(d.byte_counts().total(), d.bytes_in());
        assert_eq!(d.counts().unparsable, 1);
    }
}
