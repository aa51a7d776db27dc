//! The event state machine: walks the records of an [`Input`] by the MCAP framing, decodes
//! chunks and messages into [`RecordedEvent`]s, and turns damage into diagnostic events. It
//! logs nothing: damage is kept ([`EventStream::damage`]) and undecodable messages counted
//! ([`EventStream::undecodable`]) for the caller ([`super::reader::EventReader`] logs them).

use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::read::ChannelAccumulator;
use mcap::records::{op, Metadata, Record};
use mcap::{McapError, McapResult};
use prost::Message as _;

use super::chunk::{ChunkBuf, ChunkDecompressor};
use super::damage::ReadDamage;
use super::error::RecordError;
use super::framing::{
    chunk_times_of, find_next_record, footer_of_tail, truncation_error, valid_opcode, FOOTER_TAIL,
    MAX_CHUNK, MESSAGE_HEADER, OP_METADATA,
};
use super::input::{read_up_to, Input};
use super::live_file::TrailerKind;
use super::sample_decoder::{decode_sample_in, decode_sample_prost_in};
use super::schema::{
    diagnostic_from_pb, fix_from_pb, speed_from_pb, DiagnosticPb, GpsStatusPb, SegmentMarkerPb,
    VehicleSpeedPb, TOPIC_ACCEL, TOPIC_DIAGNOSTICS, TOPIC_EVENTS, TOPIC_GPS, TOPIC_GPS_STATUS,
    TOPIC_LOG, TOPIC_MARKERS, TOPIC_METRICS, TOPIC_NOTES, TOPIC_RESULTS, TOPIC_SPEED,
};
use crate::event::Sample;
use crate::event::{Diagnostic, DiagnosticKind, Marker, SourceEvent};

/// One event read back from a recording.
#[derive(Debug, Clone, PartialEq)]
pub enum RecordedEvent {
    /// A sample, marker or diagnostic, as the source gave it to the recorder.
    Source(SourceEvent),
    /// A per-segment result: its log time (ns) and JSON text.
    Result { time_ns: i64, json: String },
}

#[derive(Clone, Copy, PartialEq, Debug)]
pub(super) enum Kind {
    /// No channel record with this id seen yet.
    Undefined,
    Accel,
    Diagnostic,
    Marker,
    Result,
    /// `/gps` (`foxglove.LocationFix`): a fix, with the status just before it.
    Gps,
    /// `/gps/status`: held for the `/gps` message that follows it.
    GpsStatus,
    Speed,
    /// Channels derived from the events for Foxglove (`/log`, `/events`, `/live/metrics`):
    /// not events, not counted as skipped.
    Derived,
    Unknown,
    /// Every channel of a tapping reader: its messages go to the [`MessageTap`].
    Tapped,
}

/// Takes every message record of a tapping reader ([`EventStream::with_tap`]) in place of
/// decoding it into an event (`inspect` counts messages this way, in the same single pass
/// that finds the damage).
pub(super) trait MessageTap: Send {
    /// A message on channel `channel_id` (defined in `channels`), its payload `data`.
    fn message(
        &mut self,
        channels: &ChannelAccumulator<'static>,
        channel_id: u16,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    );
    /// The run of messages at the reader's position in a chunk, in one loop: the default
    /// calls [`Self::message`] on each (a static call, inlined into the tap's own copy of this
    /// method), so a chunk costs one dynamic call instead of one per message.
    #[inline]
    fn messages(&mut self, channels: &ChannelAccumulator<'static>, run: &mut TappedRun<'_>) {
        for m in run {
            self.message(channels, m.channel_id, m.log_time, m.publish_time, m.data);
        }
    }
    /// The tap back as its own type (see [`EventStream::take_tap`]).
    fn into_any(self: Box<Self>) -> Box<dyn std::any::Any>;
}

/// One message record of a [`TappedRun`].
pub(super) struct TappedMessage<'a> {
    pub(super) channel_id: u16,
    pub(super) log_time: u64,
    pub(super) publish_time: u64,
    pub(super) data: &'a [u8],
}

/// The message records from a position in a tapping reader's chunk up to the first record
/// that is not one (a schema or channel record, a message on a channel not defined yet, a
/// length that does not fit): each of those is left to the reader's general path, which
/// handles it (and its errors) as before. A message is taken here exactly when the general
/// path would hand it to the tap.
pub(super) struct TappedRun<'a> {
    records: &'a [u8],
    /// Offset of the next record in `records`.
    pos: usize,
    kinds: &'a [Kind],
}

impl<'a> Iterator for TappedRun<'a> {
    type Item = TappedMessage<'a>;

    #[inline(always)]
    fn next(&mut self) -> Option<TappedMessage<'a>> {
        let rest = self.records.get(self.pos..)?;
        let (&[op::MESSAGE], r) = rest.split_first_chunk::<1>()? else {
            return None;
        };
        let (len, r) = r.split_first_chunk::<8>()?;
        let len = u64::from_le_bytes(*len);
        if len < MESSAGE_HEADER as u64 || len > r.len() as u64 {
            return None;
        }
        let (h, data) = r[..len as usize].split_at(MESSAGE_HEADER);
        let channel_id = u16::from_le_bytes([h[0], h[1]]);
        if self.kinds.get(channel_id as usize) != Some(&Kind::Tapped) {
            return None;
        }
        self.pos += 9 + len as usize;
        Some(TappedMessage {
            channel_id,
            log_time: u64::from_le_bytes(h[6..14].try_into().expect("8 bytes")),
            publish_time: u64::from_le_bytes(h[14..22].try_into().expect("8 bytes")),
            data,
        })
    }
}

impl Kind {
    pub(super) fn of_topic(topic: &str) -> Kind {
        match topic {
            TOPIC_ACCEL => Kind::Accel,
            TOPIC_DIAGNOSTICS => Kind::Diagnostic,
            TOPIC_MARKERS => Kind::Marker,
            TOPIC_RESULTS => Kind::Result,
            TOPIC_GPS => Kind::Gps,
            TOPIC_GPS_STATUS => Kind::GpsStatus,
            TOPIC_SPEED => Kind::Speed,
            TOPIC_LOG | TOPIC_EVENTS | TOPIC_METRICS | TOPIC_NOTES => Kind::Derived,
            _ => Kind::Unknown,
        }
    }
}

/// Read buffer for record headers and small top-level records; chunk bodies are read past it
/// straight into [`EventStream::record`].
const READ_BUF: usize = 16 * 1024;

/// The state machine behind [`super::reader::EventReader`] (see [`super::reader::read_events`]).
///
/// Walks the records by the MCAP framing (not with the crate's `LinearReader`: with
/// `emit_chunks` it panics on the `!0` length of a chunk the writer had not finished, as a
/// `kill -9` leaves it), reads each chunk record straight into one reused buffer (records it
/// does not need, like message indexes, are seeked past), decompresses it whole into another,
/// checks its CRC, and walks the records inside. Samples are decoded by
/// [`super::sample_decoder::decode_sample`].
pub(super) struct EventStream {
    path: PathBuf,
    /// Positioned at file offset `offset`, the start of the next top-level record.
    file: BufReader<Input>,
    offset: u64,
    /// File length as last seen (re-read when a skipped record seems to run past it).
    file_len: u64,
    /// Body of the current top-level record (reused; only `..len` of it is meaningful).
    record: Vec<u8>,
    /// Records of the current chunk (decompressed), and the offset of the next one.
    chunk: ChunkBuf,
    pos: usize,
    /// File offset of the current chunk record (for errors).
    chunk_offset: u64,
    /// The zstd and LZ4 contexts, reused from chunk to chunk.
    decompressor: ChunkDecompressor,
    /// Schema/channel bookkeeping, with the same checks as `mcap::MessageStream`.
    channels: ChannelAccumulator<'static>,
    /// Channel id -> kind.
    kinds: Vec<Kind>,
    skipped: u64,
    /// Messages on a known channel that did not decode (also in `skipped`), and the channel
    /// of the last one.
    undecodable: (u64, u16),
    done: bool,
    /// Damage is an error (the first one ends the reading) instead of a diagnostic event.
    strict: bool,
    /// What could not be read so far.
    damage: Vec<ReadDamage>,
    /// A diagnostic event about damage, to yield next.
    queued: Option<RecordedEvent>,
    /// Log time range of the chunk being read (from its header).
    chunk_times: (u64, u64),
    /// Length of the current chunk record, header included.
    record_len: u64,
    /// Last message end time of a good chunk (for the range lost in unreadable bytes).
    last_good_end_ns: u64,
    /// Top-level metadata records read so far, in file order.
    metadata: Vec<Metadata>,
    /// Where messages go instead of being decoded, if set.
    tap: Option<Box<dyn MessageTap>>,
    /// The `/gps/status` waiting for its `/gps`.
    pending: PendingStatus,
}

/// The `/gps/status` message waiting for its `/gps` message (same log time), if any.
#[derive(Debug, Default)]
pub(super) struct PendingStatus(Option<(u64, GpsStatusPb)>);

/// What decoding a message gave.
pub(super) enum Decoded {
    Event(RecordedEvent),
    /// Decoded and kept for the next message (a `/gps/status`): not an event, not skipped.
    Held,
    /// Not an event (unknown topic, bad payload).
    None,
}

/// A message on channel `kind` (`pending`: the `/gps/status` before a `/gps`).
pub(super) fn decode_event(
    kind: Kind,
    log_time: u64,
    publish_time: u64,
    data: &[u8],
    pending: &mut PendingStatus,
) -> Decoded {
    match kind {
        Kind::GpsStatus => match GpsStatusPb::decode(data) {
            Ok(st) => {
                pending.0 = Some((log_time, st));
                Decoded::Held
            }
            Err(_) => {
                pending.0 = None;
                Decoded::None
            }
        },
        Kind::Gps => {
            let status = pending
                .0
                .take()
                .filter(|(t, _)| *t == log_time)
                .map(|(_, st)| st);
            match foxglove::messages::LocationFix::decode(data)
                .ok()
                .and_then(|loc| fix_from_pb(&loc, status, log_time))
            {
                Some(f) => Decoded::Event(RecordedEvent::Source(SourceEvent::Fix(Box::new(f)))),
                None => Decoded::None,
            }
        }
        k => match decode_other(k, log_time, publish_time, data) {
            Some(ev) => Decoded::Event(ev),
            None => Decoded::None,
        },
    }
}

/// A message on a channel other than the fixes', or `None` if it is not an event.
fn decode_other(
    kind: Kind,
    log_time: u64,
    publish_time: u64,
    data: &[u8],
) -> Option<RecordedEvent> {
    match kind {
        Kind::Accel => {
            let s = decode_sample_in(data, log_time, publish_time)
                .or_else(|| decode_sample_prost_in(data, log_time, publish_time))?;
            Some(RecordedEvent::Source(SourceEvent::Sample(s)))
        }
        Kind::Diagnostic => {
            let d = diagnostic_from_pb(DiagnosticPb::decode(data).ok()?)?;
            Some(RecordedEvent::Source(SourceEvent::Diagnostic(d)))
        }
        Kind::Marker => {
            let pb = SegmentMarkerPb::decode(data).ok()?;
            Some(RecordedEvent::Source(SourceEvent::Marker(Marker {
                time_s: pb.time_s,
                label: pb.label,
            })))
        }
        Kind::Result => Some(RecordedEvent::Result {
            time_ns: log_time.min(i64::MAX as u64) as i64,
            json: String::from_utf8(data.to_vec()).ok()?,
        }),
        Kind::Speed => {
            let s = speed_from_pb(VehicleSpeedPb::decode(data).ok()?, log_time);
            Some(RecordedEvent::Source(SourceEvent::Speed(s)))
        }
        Kind::Gps | Kind::GpsStatus => None,
        Kind::Derived | Kind::Unknown | Kind::Undefined | Kind::Tapped => None,
    }
}

/// What a record did to the reader.
enum Step {
    Event(RecordedEvent),
    /// A message that is not an event (counted as skipped); the channel id if it is on an
    /// event channel but does not decode.
    Skipped(Option<u16>),
    Nothing,
}

impl EventStream {
    /// Messages that could not be decoded or were on unknown topics (counted, skipped).
    pub(super) fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Messages on an event channel that did not decode so far, and the last one's channel.
    pub(super) fn undecodable(&self) -> (u64, u16) {
        self.undecodable
    }

    /// What the errors and damage name the input by.
    pub(super) fn path(&self) -> &Path {
        &self.path
    }

    /// Count a skipped message.
    #[inline]
    fn skip(&mut self, undecodable: Option<u16>) {
        self.skipped += 1;
        if let Some(id) = undecodable {
            self.undecodable = (self.undecodable.0 + 1, id);
        }
    }

    /// What could not be read so far (truncation, skipped chunks), in file order.
    pub(super) fn damage(&self) -> &[ReadDamage] {
        &self.damage
    }

    /// Make any damage an error that ends the reading (`--strict`), as it was before
    /// damaged files were read past.
    pub(super) fn strict(mut self, strict: bool) -> Self {
        self.strict = strict;
        self
    }

    /// Record damage: keep it, and queue a diagnostic event for the evaluator.
    fn damaged(&mut self, d: ReadDamage) {
        let kind = match &d {
            ReadDamage::Truncated {
                valid_end,
                file_len,
                ..
            } => DiagnosticKind::Truncated {
                valid_end: *valid_end,
                file_len: *file_len,
            },
            ReadDamage::CorruptChunk {
                offset,
                start_ns,
                end_ns,
                ..
            } => DiagnosticKind::CorruptChunk {
                offset: *offset,
                start_ns: *start_ns,
                end_ns: *end_ns,
            },
        };
        self.queued = Some(RecordedEvent::Source(SourceEvent::Diagnostic(Diagnostic {
            mono_time_ns: 0,
            kind,
            detail: format!("{}: {d}", self.path.display()),
        })));
        self.damage.push(d);
    }

    /// A chunk that is all there but does not decode: skip it (or, strict, fail).
    fn bad_chunk(&mut self, e: McapError, len: u64) -> Option<Result<RecordedEvent, RecordError>> {
        if self.strict {
            return self.fail(e);
        }
        self.chunk.clear();
        self.pos = 0;
        let (start_ns, end_ns) = self.chunk_times;
        let d = ReadDamage::CorruptChunk {
            offset: self.chunk_offset,
            len,
            start_ns,
            end_ns,
            reason: format!("chunk at byte {}: {e}", self.chunk_offset),
        };
        self.damaged(d);
        self.queued.take().map(Ok)
    }

    /// After the data end: whether the file was finalised by the recorder, as `inspect` tells
    /// (a footer with summary offsets, [`TrailerKind::Final`]; a live trailer has none, a file
    /// cut after its data has no footer). A file is read at its end; a stream to its end (the
    /// summary is small).
    fn closed_at_end(&mut self) -> io::Result<bool> {
        let mut tail = [0u8; FOOTER_TAIL];
        let got = match self.file.get_ref() {
            Input::Stream(_) => {
                let mut rest = Vec::new();
                self.file.read_to_end(&mut rest)?;
                let n = rest.len().min(FOOTER_TAIL);
                tail[FOOTER_TAIL - n..].copy_from_slice(&rest[rest.len() - n..]);
                n
            }
            _ => {
                let len = self.input_len().unwrap_or(0);
                if len < self.offset + FOOTER_TAIL as u64 {
                    return Ok(false);
                }
                self.file.seek(SeekFrom::Start(len - FOOTER_TAIL as u64))?;
                read_up_to(&mut self.file, &mut tail)?
            }
        };
        Ok(got == FOOTER_TAIL
            && footer_of_tail(&tail)
                .is_some_and(|f| TrailerKind::of_footer(&f) == TrailerKind::Final))
    }

    /// A recording read to its data end but never closed: every message up to its last
    /// flush is there (not damage: nothing that is in the file was lost), said with a
    /// diagnostic so the last segment is flagged `not_closed`.
    fn not_closed(&mut self) -> Option<Result<RecordedEvent, RecordError>> {
        Some(Ok(RecordedEvent::Source(SourceEvent::Diagnostic(
            Diagnostic {
                mono_time_ns: 0,
                kind: DiagnosticKind::NotClosed,
                detail: format!(
                    "{}: never closed (the recorder was killed or the power cut): readable up to its last flush",
                    self.path.display()
                ),
            },
        ))))
    }

    /// The file ends early (or the framing is broken past repair): stop, reporting where.
    fn truncated(&mut self, e: McapError) -> Option<Result<RecordedEvent, RecordError>> {
        if self.strict {
            return self.fail(e);
        }
        self.stop();
        // A plain stream's length is unknown: the bytes read up to the cut.
        let file_len = self.input_len().unwrap_or(self.offset);
        let d = ReadDamage::Truncated {
            valid_end: self.offset,
            file_len,
            reason: e.to_string(),
        };
        self.damaged(d);
        self.queued.take().map(Ok)
    }

    /// Bytes at `self.offset` do not frame a record (a damaged record header): look for the
    /// next chunk (or the data end) and go on from there, reporting the bytes in between.
    fn resync(&mut self, e: McapError) -> Option<Result<RecordedEvent, RecordError>> {
        if self.strict {
            return self.fail(e);
        }
        if self.file.get_ref().is_stream() {
            // No way back to search for the next chunk: the rest is lost, as after a cut.
            return self.truncated(e);
        }
        let from = self.offset;
        let len = match self.file.get_ref().len() {
            Ok(len) => len.unwrap_or(0),
            Err(io) => return self.io_fail(io),
        };
        let found = match find_next_record(self.file.get_mut(), len, from + 1) {
            Ok(f) => f,
            Err(io) => return self.io_fail(io),
        };
        let Some((at, next_start_ns)) = found else {
            return self.truncated(e);
        };
        if let Err(io) = self.file.seek(SeekFrom::Start(at)) {
            return self.io_fail(io);
        }
        self.offset = at;
        self.chunk.clear();
        self.pos = 0;
        let d = ReadDamage::CorruptChunk {
            offset: from,
            len: at - from,
            start_ns: self.last_good_end_ns,
            end_ns: next_start_ns.unwrap_or(u64::MAX),
            reason: format!("unreadable record at byte {from}: {e}"),
        };
        self.damaged(d);
        self.queued.take().map(Ok)
    }

    /// A schema, channel or message record (top level or inside a chunk).
    #[inline(always)]
    fn record(
        channels: &mut ChannelAccumulator<'static>,
        kinds: &mut Vec<Kind>,
        tap: Option<&mut (dyn MessageTap + 'static)>,
        pending: &mut PendingStatus,
        op: u8,
        body: &[u8],
    ) -> McapResult<Step> {
        match op {
            op::MESSAGE => {
                let Some((h, data)) = body.split_first_chunk::<MESSAGE_HEADER>() else {
                    return Err(McapError::UnexpectedEoc);
                };
                let id = u16::from_le_bytes([h[0], h[1]]);
                let kind = kinds.get(id as usize).copied().unwrap_or(Kind::Undefined);
                let log_time = u64::from_le_bytes(h[6..14].try_into().expect("8 bytes"));
                if kind == Kind::Undefined {
                    let seq = u32::from_le_bytes(h[2..6].try_into().expect("4 bytes"));
                    return Err(McapError::UnknownChannel(seq, id));
                }
                let publish_time = u64::from_le_bytes(h[14..22].try_into().expect("8 bytes"));
                if let (Kind::Tapped, Some(tap)) = (kind, tap) {
                    tap.message(channels, id, log_time, publish_time, data);
                    return Ok(Step::Nothing);
                }
                Ok(
                    match decode_event(kind, log_time, publish_time, data, pending) {
                        Decoded::Event(ev) => Step::Event(ev),
                        Decoded::Held => Step::Nothing,
                        Decoded::None if kind == Kind::Derived => Step::Nothing,
                        Decoded::None => Step::Skipped((kind != Kind::Unknown).then_some(id)),
                    },
                )
            }
            op::SCHEMA => {
                if let Record::Schema { header, data } = mcap::parse_record(op, body)? {
                    channels.add_schema_from_slice(header, &data)?;
                }
                Ok(Step::Nothing)
            }
            op::CHANNEL => {
                if let Record::Channel(c) = mcap::parse_record(op, body)? {
                    let kind = match tap {
                        Some(_) => Kind::Tapped,
                        None => Kind::of_topic(&c.topic),
                    };
                    let id = c.id as usize;
                    channels.add_channel(c)?;
                    if kinds.len() <= id {
                        kinds.resize(id + 1, Kind::Undefined);
                    }
                    kinds[id] = kind;
                }
                Ok(Step::Nothing)
            }
            _ => Ok(Step::Nothing),
        }
    }

    /// Skip the `len`-byte body of the record whose header was just read, checking that the
    /// file holds it (as reading it would); `false` if it does not.
    fn skip_body(&mut self, len: u64) -> io::Result<bool> {
        if self.file.get_ref().is_stream() {
            // No seeking: read the body and drop it.
            let n = io::copy(&mut (&mut self.file).take(len), &mut io::sink())?;
            return Ok(n == len);
        }
        let end = self.offset + 9 + len;
        if end > self.file_len {
            // The file may have grown since we looked.
            self.file_len = self.file.get_ref().len()?.unwrap_or(u64::MAX);
            if end > self.file_len {
                return Ok(false);
            }
        }
        self.file.seek_relative(len as i64)?;
        Ok(true)
    }

    /// The input's length as of now (`None` for a plain stream, or if it cannot be had).
    fn input_len(&self) -> Option<u64> {
        self.file.get_ref().len().ok().flatten()
    }

    /// Top-level metadata records read so far (all of them once the reader is at the end).
    pub(super) fn metadata(&self) -> &[Metadata] {
        &self.metadata
    }

    /// Stop for good (nothing is yielded after an error, not even the rest of a chunk).
    fn stop(&mut self) {
        self.done = true;
        self.chunk.clear();
    }

    fn io_fail(&mut self, e: io::Error) -> Option<Result<RecordedEvent, RecordError>> {
        self.stop();
        Some(Err(RecordError::io(&self.path, e)))
    }

    fn fail(&mut self, e: McapError) -> Option<Result<RecordedEvent, RecordError>> {
        self.stop();
        let err = match e {
            // A chunk that is all there but does not decode: name the chunk.
            McapError::BadChunkCrc { .. }
            | McapError::DecompressionError(_)
            | McapError::UnsupportedCompression(_)
            | McapError::ChunkTooLarge(_) => {
                let file_len = self.input_len().unwrap_or(self.offset);
                RecordError::Truncated {
                    path: self.path.clone(),
                    valid_end: self.chunk_offset,
                    file_len,
                    reason: format!("chunk at byte {}: {e}", self.chunk_offset),
                }
            }
            e if matches!(self.file.get_ref(), Input::File(_)) => {
                truncation_error(&self.path, e.to_string())
            }
            // A stream cannot be walked again: the last complete record ends where the
            // failed one starts (`offset` only moves past complete records).
            e => RecordError::Truncated {
                path: self.path.clone(),
                valid_end: self.offset,
                file_len: self.input_len().unwrap_or(self.offset),
                reason: e.to_string(),
            },
        };
        Some(Err(err))
    }
}

impl EventStream {
    /// The next record of the current chunk if it is a decodable sample message.
    #[inline(always)]
    pub(super) fn next_sample(&mut self) -> Option<Sample> {
        let rest = self.chunk.as_slice().get(self.pos..)?;
        let (&[op::MESSAGE], r) = rest.split_first_chunk::<1>()? else {
            return None;
        };
        let (len, r) = r.split_first_chunk::<8>()?;
        let len = u64::from_le_bytes(*len);
        if len < MESSAGE_HEADER as u64 || len > r.len() as u64 {
            return None;
        }
        let id = u16::from_le_bytes([r[0], r[1]]) as usize;
        if self.kinds.get(id) != Some(&Kind::Accel) {
            return None;
        }
        let log_time = u64::from_le_bytes(r[6..14].try_into().expect("8 bytes"));
        let publish_time = u64::from_le_bytes(r[14..22].try_into().expect("8 bytes"));
        let s = decode_sample_in(&r[MESSAGE_HEADER..len as usize], log_time, publish_time)?;
        self.pos += 9 + len as usize;
        Some(s)
    }

    /// Everything but the fast path of [`Self::next_sample`]: other records of the chunk, the
    /// next top-level record, errors and the end.
    #[inline(never)]
    pub(super) fn next_other(&mut self) -> Option<Result<RecordedEvent, RecordError>> {
        if let Some(ev) = self.queued.take() {
            return Some(Ok(ev));
        }
        'outer: while !self.done {
            // Records inside the current chunk.
            while self.pos < self.chunk.as_slice().len() {
                if let Some(tap) = self.tap.as_deref_mut() {
                    let mut run = TappedRun {
                        records: self.chunk.as_slice(),
                        pos: self.pos,
                        kinds: &self.kinds,
                    };
                    tap.messages(&self.channels, &mut run);
                    self.pos = run.pos;
                    if self.pos >= self.chunk.as_slice().len() {
                        break;
                    }
                }
                if let Some(s) = self.next_sample() {
                    return Some(Ok(RecordedEvent::Source(SourceEvent::Sample(s))));
                }
                let rest = &self.chunk.as_slice()[self.pos..];
                let Some((&[op], rest)) = rest.split_first_chunk::<1>() else {
                    unreachable!("pos < len")
                };
                let Some((len, rest)) = rest.split_first_chunk::<8>() else {
                    let n = self.record_len;
                    return self.bad_chunk(McapError::UnexpectedEoc, n);
                };
                let len = u64::from_le_bytes(*len);
                if len > rest.len() as u64 {
                    let n = self.record_len;
                    return self.bad_chunk(McapError::UnexpectedEoc, n);
                }
                let body = &rest[..len as usize];
                self.pos += 9 + len as usize;
                match Self::record(
                    &mut self.channels,
                    &mut self.kinds,
                    self.tap.as_deref_mut(),
                    &mut self.pending,
                    op,
                    body,
                ) {
                    Ok(Step::Event(ev)) => return Some(Ok(ev)),
                    Ok(Step::Skipped(ch)) => self.skip(ch),
                    Ok(Step::Nothing) => {}
                    Err(e) => {
                        let n = self.record_len;
                        return self.bad_chunk(e, n);
                    }
                }
            }
            if !self.chunk.as_slice().is_empty() {
                self.last_good_end_ns = self.chunk_times.1;
                self.chunk.clear();
                self.pos = 0;
            }
            // The next top-level record: header, then (for the records we use) the body.
            let mut head = [0u8; 9];
            match read_up_to(&mut self.file, &mut head) {
                Ok(9) => {}
                // EOF between records, before the data end: every record is there, but the
                // file was cut (a recording that was never closed).
                Ok(0) => return self.truncated(McapError::UnexpectedEof),
                Ok(_) => return self.truncated(McapError::UnexpectedEof),
                Err(e) => return self.io_fail(e),
            }
            let opcode = head[0];
            let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
            if !valid_opcode(opcode) {
                return self.resync(McapError::UnexpectedEoc);
            }
            if len > MAX_CHUNK {
                return self.resync(McapError::RecordTooLarge { opcode, len });
            }
            let at = self.offset;
            if !matches!(
                opcode,
                op::CHUNK | op::SCHEMA | op::CHANNEL | op::MESSAGE | OP_METADATA
            ) {
                match self.skip_body(len) {
                    Ok(true) => {}
                    Ok(false) => {
                        // Past the end: a cut file, or a damaged length followed by more.
                        return self.resync(McapError::UnexpectedEof);
                    }
                    Err(e) => return self.io_fail(e),
                }
                self.offset += 9 + len;
                // Like `MessageReader` with `skip_end_magic`: stop at data end (or a footer).
                if matches!(opcode, op::DATA_END | op::FOOTER) {
                    self.done = true;
                    if opcode == op::DATA_END {
                        match self.closed_at_end() {
                            Ok(true) => {}
                            Ok(false) => return self.not_closed(),
                            Err(e) => return self.io_fail(e),
                        }
                    }
                }
                continue 'outer;
            }
            let len = len as usize;
            if self.record.len() < len {
                self.record.resize(len, 0);
            }
            if self.offset + 9 + len as u64 > self.file_len {
                self.file_len = match self.file.get_ref().len() {
                    Ok(len) => len.unwrap_or(u64::MAX),
                    Err(e) => return self.io_fail(e),
                };
                if self.offset + 9 + len as u64 > self.file_len {
                    if let Err(e) = self.file.seek(SeekFrom::Start(self.offset)) {
                        return self.io_fail(e);
                    }
                    return self.resync(McapError::UnexpectedEof);
                }
            }
            match self.file.read_exact(&mut self.record[..len]) {
                Ok(()) => {}
                Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
                    return self.truncated(McapError::UnexpectedEof)
                }
                Err(e) => return self.io_fail(e),
            }
            self.offset += 9 + len as u64;
            let body = &self.record[..len];
            let step = match opcode {
                op::CHUNK => {
                    self.chunk_offset = at;
                    self.record_len = 9 + len as u64;
                    let r = match mcap::parse_record(opcode, body) {
                        Ok(Record::Chunk { header, data }) => {
                            self.chunk_times = (header.message_start_time, header.message_end_time);
                            self.decompressor.load(&header, &data, &mut self.chunk)
                        }
                        Ok(_) => Ok(()),
                        Err(e) => {
                            self.chunk_times = chunk_times_of(body);
                            Err(e)
                        }
                    };
                    self.pos = 0;
                    if let Err(e) = r {
                        let n = self.record_len;
                        return self.bad_chunk(e, n);
                    }
                    continue 'outer;
                }
                // Kept for the caller (an unparsable one is skipped, as `scan_records` does).
                OP_METADATA => {
                    if let Ok(Record::Metadata(m)) = mcap::parse_record(opcode, body) {
                        self.metadata.push(m);
                    }
                    Ok(Step::Nothing)
                }
                _ => Self::record(
                    &mut self.channels,
                    &mut self.kinds,
                    self.tap.as_deref_mut(),
                    &mut self.pending,
                    opcode,
                    body,
                ),
            };
            match step {
                Ok(Step::Event(ev)) => return Some(Ok(ev)),
                Ok(Step::Skipped(ch)) => self.skip(ch),
                Ok(Step::Nothing) => {}
                Err(e) => return self.fail(e),
            }
        }
        self.queued.take().map(Ok)
    }
}

impl EventStream {
    /// A reader positioned just past the magic of `input` (`file_len` bytes long, if known).
    pub(super) fn new(path: PathBuf, input: Input, file_len: u64) -> EventStream {
        EventStream {
            path,
            file: BufReader::with_capacity(READ_BUF, input),
            offset: 8,
            file_len,
            record: Vec::new(),
            chunk: ChunkBuf::default(),
            pos: 0,
            chunk_offset: 8,
            decompressor: ChunkDecompressor::default(),
            channels: ChannelAccumulator::default(),
            kinds: Vec::new(),
            skipped: 0,
            undecodable: (0, 0),
            done: false,
            strict: false,
            damage: Vec::new(),
            queued: None,
            chunk_times: (0, 0),
            last_good_end_ns: 0,
            record_len: 0,
            metadata: Vec::new(),
            tap: None,
            pending: PendingStatus::default(),
        }
    }

    /// Hand every message to `tap` instead of decoding it (set before reading: events are
    /// then only the damage diagnostics).
    pub(super) fn with_tap(mut self, tap: Box<dyn MessageTap>) -> Self {
        self.tap = Some(tap);
        self
    }

    /// The tap given to [`Self::with_tap`], taken back (no more messages reach it).
    pub(super) fn take_tap(&mut self) -> Option<Box<dyn MessageTap>> {
        self.tap.take()
    }
}
