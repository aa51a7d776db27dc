//! gpsd's JSON protocol (<https://gpsd.gitlab.io/gpsd/gpsd_json.html>), sans-IO: the report
//! lines gpsd sends after [`WATCH_REQUEST`] to position [`Fix`]es, no-fix reports and counted bad
//! lines. The TCP connection and the clock are `sources::gps`.
//!
//! * One JSON object per line, told apart by `class`. `TPV` with `mode` 2 (2-D) or 3 (3-D) and
//!   a `lat`/`lon` is one [`Fix`]: `lat`, `lon`, `altMSL` (else `alt`, which is MSL in gpsd
//!   before 3.20; 3-D fixes only), `speed` (m/s), `track` (°), `time` (ISO 8601 UTC →
//!   `gps_time_ns`), `status` (2 DGPS, 3 RTK fixed, 4 RTK float, 5/6 dead reckoning, else GPS),
//!   and the satellites used (`uSat`, else the `used` entries of `satellites`) and `hdop` of the
//!   latest `SKY`. `TPV` with `mode` 0 or 1 is a [`GpsdStep::NoFix`].
//! * `VERSION`, `DEVICES`, `DEVICE`, `WATCH`, `GST`, `ATT`, … are counted and skipped.
//! * A line that is not a JSON object with a string `class` (or a `TPV` of mode ≥ 2 without a
//!   position in range) is a [`GpsdStep::Bad`] with its byte offset; decoding goes on.
//!
//! `host_time_ns` of a fix is left 0 for the source to stamp (gpsd sends a `TPV` as the epoch
//! completes). Every byte is counted in [`GpsdByteCounts`].

use serde::Deserialize;

use super::lines::{LineBuffer, LineStep};
use crate::event::{Fix, FixQuality};

/// What to send on connecting: JSON reports, no NMEA pass-through.
pub const WATCH_REQUEST: &[u8] = b"?WATCH={\"enable\":true,\"json\":true}\n";

/// Longest line, its `\n` included (a `SKY` with many satellites runs to a few KiB).
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// Input bytes by what they were (line ends included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GpsdByteCounts {
    pub tpv: u64,
    pub sky: u64,
    /// Reports of other classes.
    pub other: u64,
    pub bad: u64,
    pub blank: u64,
}

impl GpsdByteCounts {
    /// All bytes counted.
    pub fn total(&self) -> u64 {
        self.tpv + self.sky + self.other + self.bad + self.blank
    }
}

/// Lines by what they were.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GpsdCounts {
    pub tpv: u64,
    pub sky: u64,
    pub other: u64,
    pub bad: u64,
    pub blank: u64,
    pub fixes: u64,
    pub no_fix: u64,
}

/// One step of [`GpsdDecoder::poll`].
#[derive(Debug, Clone, PartialEq)]
pub enum GpsdStep {
    Fix(Box<Fix>),
    /// A `TPV` of mode 0 (unknown) or 1 (no fix).
    NoFix {
        offset: u64,
        mode: u8,
    },
    /// A line that is not a report, counted; decoding goes on.
    Bad {
        /// 1-based line number.
        line: u64,
        /// Byte offset of the line's first byte.
        offset: u64,
    },
    /// Write more input.
    NeedData,
    /// All input decoded.
    End,
}

#[derive(Debug, Deserialize)]
struct Report {
    class: String,
    #[serde(default)]
    mode: Option<u8>,
    #[serde(default)]
    status: Option<i64>,
    #[serde(default)]
    time: Option<String>,
    #[serde(default)]
    lat: Option<f64>,
    #[serde(default)]
    lon: Option<f64>,
    #[serde(default, rename = "altMSL")]
    alt_msl: Option<f64>,
    #[serde(default)]
    alt: Option<f64>,
    #[serde(default)]
    speed: Option<f64>,
    #[serde(default)]
    track: Option<f64>,
    #[serde(default, rename = "uSat")]
    u_sat: Option<u32>,
    #[serde(default)]
    hdop: Option<f64>,
    #[serde(default)]
    satellites: Option<Vec<Satellite>>,
}

#[derive(Debug, Deserialize)]
struct Satellite {
    #[serde(default)]
    used: bool,
}

/// `2005-06-08T10:34:48.283Z` → ns since the Unix epoch.
fn iso_time_ns(s: &str) -> Option<i64> {
    chrono::DateTime::parse_from_rfc3339(s)
        .ok()?
        .timestamp_nanos_opt()
}

/// The sans-IO gpsd decoder: feed it with [`GpsdDecoder::push`], take steps with
/// [`GpsdDecoder::poll`] until [`GpsdStep::NeedData`] (or, after
/// [`GpsdDecoder::finish`], [`GpsdStep::End`]).
#[derive(Debug)]
pub struct GpsdDecoder {
    lines: LineBuffer,
    counts: GpsdCounts,
    bytes: GpsdByteCounts,
    /// Input bytes of the line buffers before the last [`GpsdDecoder::reset`].
    lines_base: u64,
    /// Satellites used and HDOP of the latest `SKY`.
    sky: (Option<u32>, Option<f64>),
}

impl Default for GpsdDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl GpsdDecoder {
    pub fn new() -> Self {
        GpsdDecoder {
            lines: LineBuffer::new(MAX_LINE_BYTES),
            counts: GpsdCounts::default(),
            bytes: GpsdByteCounts::default(),
            lines_base: 0,
            sky: (None, None),
        }
    }

    /// Copies as much of `data` as fits; returns the number of bytes taken.
    pub fn push(&mut self, data: &[u8]) -> usize {
        self.lines.push(data)
    }

    /// The input has ended.
    pub fn finish(&mut self) {
        self.lines.finish();
    }

    /// The connection was cut: the partial line (counted bad) and the latest `SKY` are dropped.
    pub fn reset(&mut self) {
        self.bytes.bad += self.lines.bytes_dropped();
        let pending = self.bytes_in() - self.bytes.total();
        if pending > 0 {
            self.bytes.bad += pending;
            self.counts.bad += 1;
        }
        self.lines_base += self.lines.bytes_in();
        self.lines = LineBuffer::new(MAX_LINE_BYTES);
        self.sky = (None, None);
    }

    /// Lines by what they were, fixes and no-fix reports.
    pub fn counts(&self) -> GpsdCounts {
        self.counts
    }

    /// Input bytes by what they were.
    pub fn byte_counts(&self) -> GpsdByteCounts {
        GpsdByteCounts {
            bad: self.bytes.bad + self.lines.bytes_dropped(),
            ..self.bytes
        }
    }

    /// Input bytes given so far.
    pub fn bytes_in(&self) -> u64 {
        self.lines_base + self.lines.bytes_in()
    }

    /// The next fix, no-fix report or bad line, or what is needed to go on.
    pub fn poll(&mut self) -> GpsdStep {
        loop {
            let l = match self.lines.next_line() {
                LineStep::Line(l) => l,
                LineStep::TooLong { number, offset } => {
                    self.counts.bad += 1;
                    return GpsdStep::Bad {
                        line: number,
                        offset: self.lines_base + offset,
                    };
                }
                LineStep::NeedData => return GpsdStep::NeedData,
                LineStep::End => return GpsdStep::End,
            };
            let offset = self.lines_base + l.offset;
            let consumed = l.consumed();
            let text = self.lines.bytes(&l);
            if text.iter().all(u8::is_ascii_whitespace) {
                self.counts.blank += 1;
                self.bytes.blank += consumed;
                continue;
            }
            let report: Report = match serde_json::from_slice(text) {
                Ok(r) => r,
                Err(_) => {
                    self.counts.bad += 1;
                    self.bytes.bad += consumed;
                    return GpsdStep::Bad {
                        line: l.number,
                        offset,
                    };
                }
            };
            match report.class.as_str() {
                "SKY" => {
                    self.counts.sky += 1;
                    self.bytes.sky += consumed;
                    let used = report.u_sat.or_else(|| {
                        report
                            .satellites
                            .as_ref()
                            .map(|s| s.iter().filter(|s| s.used).count() as u32)
                    });
                    // A SKY without the figures (some drivers send partial ones) keeps the last.
                    self.sky = (used.or(self.sky.0), report.hdop.or(self.sky.1));
                }
                "TPV" => {
                    let mode = report.mode.unwrap_or(0);
                    if mode < 2 {
                        self.counts.tpv += 1;
                        self.bytes.tpv += consumed;
                        self.counts.no_fix += 1;
                        return GpsdStep::NoFix { offset, mode };
                    }
                    let position = match (report.lat, report.lon) {
                        (Some(lat), Some(lon))
                            if lat.is_finite()
                                && lon.is_finite()
                                && lat.abs() <= 90.0
                                && lon.abs() <= 180.0 =>
                        {
                            Some((lat, lon))
                        }
                        _ => None,
                    };
                    let Some((lat_deg, lon_deg)) = position else {
                        self.counts.bad += 1;
                        self.bytes.bad += consumed;
                        return GpsdStep::Bad {
                            line: l.number,
                            offset,
                        };
                    };
                    self.counts.tpv += 1;
                    self.bytes.tpv += consumed;
                    self.counts.fixes += 1;
                    let quality = match report.status {
                        Some(2) => FixQuality::Dgps,
                        Some(3) => FixQuality::RtkFixed,
                        Some(4) => FixQuality::RtkFloat,
                        Some(5 | 6) => FixQuality::Estimated,
                        _ => FixQuality::Gps,
                    };
                    return GpsdStep::Fix(Box::new(Fix {
                        host_time_ns: 0,
                        gps_time_ns: report.time.as_deref().and_then(iso_time_ns),
                        lat_deg,
                        lon_deg,
                        alt_m: if mode >= 3 {
                            report.alt_msl.or(report.alt).filter(|a| a.is_finite())
                        } else {
                            None
                        },
                        speed_mps: report.speed.filter(|v| v.is_finite()),
                        track_deg: report.track.filter(|v| v.is_finite()),
                        quality,
                        satellites: self.sky.0,
                        hdop: self.sky.1,
                    }));
                }
                _ => {
                    self.counts.other += 1;
                    self.bytes.other += consumed;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(input: &[u8]) -> (Vec<GpsdStep>, GpsdDecoder) {
        let mut d = GpsdDecoder::new();
        let mut fed = 0;
        let mut out = Vec::new();
        loop {
            match d.poll() {
                GpsdStep::NeedData if fed == input.len() => d.finish(),
                GpsdStep::NeedData => fed += d.push(&input[fed..(fed + 7).min(input.len())]),
                GpsdStep::End => break,
                s => out.push(s),
            }
        }
        (out, d)
    }

    // Report lines in gpsd 3.22's style (Debian bookworm).
    const SESSION: &str = concat!(
        r#"{"class":"VERSION","release":"3.22","rev":"3.22","proto_major":3,"proto_minor":14}"#,
        "\n",
        r#"{"class":"DEVICES","devices":[{"class":"DEVICE","path":"/dev/ttyUSB0","activated":"2026-01-01T00:00:00.000Z"}]}"#,
        "\n",
        r#"{"class":"WATCH","enable":true,"json":true,"nmea":false}"#,
        "\n",
        r#"{"class":"TPV","device":"/dev/ttyUSB0","mode":1,"time":"2026-01-01T00:00:00.000Z"}"#,
        "\n",
        r#"{"class":"SKY","device":"/dev/ttyUSB0","hdop":0.9,"satellites":[{"PRN":1,"used":true},{"PRN":2,"used":false},{"PRN":3,"used":true}]}"#,
        "\n",
        r#"{"class":"TPV","device":"/dev/ttyUSB0","mode":3,"status":2,"time":"2026-01-01T00:00:01.500Z","lat":48.1173,"lon":11.516666667,"altMSL":545.4,"alt":545.4,"speed":11.5,"track":84.4}"#,
        "\n",
        "not json\n",
        r#"{"class":"TPV","mode":2,"lat":48.2,"lon":-11.6}"#,
        "\n",
        r#"{"class":"SKY","uSat":9,"nSat":14,"hdop":1.4}"#,
        "\r\n",
        r#"{"class":"TPV","mode":3,"lat":95.0,"lon":11.0}"#,
        "\n",
        r#"{"class":"TPV","mode":3,"lat":48.3,"lon":11.7,"alt":500.0}"#,
        "\n"
    );

    #[test]
    fn a_session_gives_fixes_with_the_latest_sky() {
        let (steps, d) = decode(SESSION.as_bytes());
        let fixes: Vec<&Fix> = steps
            .iter()
            .filter_map(|s| match s {
                GpsdStep::Fix(f) => Some(&**f),
                _ => None,
            })
            .collect();
        assert_eq!(fixes.len(), 3);
        let f = fixes[0];
        assert_eq!((f.lat_deg, f.lon_deg), (48.1173, 11.516666667));
        assert_eq!(f.alt_m, Some(545.4));
        assert_eq!((f.speed_mps, f.track_deg), (Some(11.5), Some(84.4)));
        assert_eq!(f.quality, FixQuality::Dgps);
        assert_eq!((f.satellites, f.hdop), (Some(2), Some(0.9)));
        assert_eq!(f.gps_time_ns, Some(1_767_225_601_500_000_000));
        assert_eq!(fixes[1].alt_m, None, "2-D fix has no altitude");
        assert_eq!(fixes[1].lon_deg, -11.6);
        assert_eq!((fixes[2].satellites, fixes[2].hdop), (Some(9), Some(1.4)));
        assert_eq!(fixes[2].alt_m, Some(500.0), "`alt` when there is no altMSL");
        assert!(matches!(steps[0], GpsdStep::NoFix { mode: 1, .. }));
        let bad: Vec<(u64, u64)> = steps
            .iter()
            .filter_map(|s| match s {
                GpsdStep::Bad { line, offset } => Some((*line, *offset)),
                _ => None,
            })
            .collect();
        let nj = SESSION.find("not json").unwrap() as u64;
        let lat95 = SESSION.find(r#"{"class":"TPV","mode":3,"lat":95"#).unwrap() as u64;
        assert_eq!(bad, [(7, nj), (10, lat95)]);
        let c = d.counts();
        assert_eq!((c.tpv, c.sky, c.other, c.bad), (4, 2, 3, 2));
        assert_eq!((c.fixes, c.no_fix), (3, 1));
        assert_eq!(d.byte_counts().total(), SESSION.len() as u64);
    }

    #[test]
    fn a_cut_line_is_counted_bad_on_reset() {
        let mut d = GpsdDecoder::new();
        d.push(b"{\"class\":\"SKY\",\"uSat\":5}\n{\"class\":\"TP");
        assert_eq!(d.poll(), GpsdStep::NeedData);
        d.reset();
        d.push(b"{\"class\":\"TPV\",\"mode\":2,\"lat\":1.0,\"lon\":2.0}\n");
        match d.poll() {
            GpsdStep::Fix(f) => assert_eq!(f.satellites, None, "SKY forgotten at reset"),
            s => panic!("{s:?}"),
        }
        assert_eq!(d.byte_counts().total(), d.bytes_in());
        assert_eq!(d.counts().bad, 1);
    }
}
