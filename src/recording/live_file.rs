//! An MCAP file that is a valid, indexed MCAP after every flush (MCAP spec
//! <https://mcap.dev/spec>), for recordings that a `kill -9` or a power loss may cut.
//!
//! Layout on disk at any time between two flushes:
//!
//! ```text
//! magic | Header | Metadata... | Schema/Channel... | (Chunk MessageIndex...)*  <- data, kept
//!       | DataEnd | Schema... Channel... Statistics ChunkIndex... MetadataIndex...  <- trailer
//!       | [SummaryOffset...] | Footer | magic                                    <- trailer
//! ```
//!
//! A chunk is built in memory and written whole, together with a fresh trailer, in one
//! positional write at the end of the data section: the trailer of the previous flush is
//! overwritten by the new chunk. Between flushes the file is therefore complete for every
//! reader (seeking readers go to the footer first and find the chunk indexes); a write cut
//! short (a crash during the write, a full disk) leaves every earlier chunk intact for linear
//! readers, and a failed write is repaired by writing the previous trailer back
//! ([`LiveMcapWriter::flush`]).
//!
//! The live trailer has no Summary Offset section (`summary_offset_start = 0`); the trailer
//! written by [`LiveMcapWriter::finish`] has one. That is how `inspect` tells a recording that
//! was never closed from a finalised one ([`TrailerKind`]).
//!
//! Why not `mcap::Writer`: it writes a chunk in place with a `u64::MAX` length until the chunk
//! is closed, and it has no way to write a summary after a chunk and go on. The records are
//! the crate's own types (`mcap::records`), serialised with `binrw` as the crate does.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, Cursor};

use binrw::BinWrite;
use mcap::records::{
    op, Channel, ChunkHeader, ChunkIndex, DataEnd, Footer, Header, MessageHeader, MessageIndex,
    MessageIndexEntry, Metadata, MetadataIndex, SchemaHeader, Statistics, SummaryOffset,
};

/// MCAP magic, at both ends of a file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Where the bytes go: positional writes, so that a failed write can be repaired. A trait so
/// that tests can inject write errors (a full disk) without filling one.
pub trait FileSink: Send {
    /// Write all of `bytes` at `offset` (a short write is an error).
    fn write_all_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()>;
    /// Truncate (or extend) the file to `len` bytes.
    fn set_len(&mut self, len: u64) -> io::Result<()>;
    /// `fdatasync`.
    fn sync_data(&mut self) -> io::Result<()>;
}

impl FileSink for File {
    fn write_all_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()> {
        std::os::unix::fs::FileExt::write_all_at(self, bytes, offset)
    }
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        File::set_len(self, len)
    }
    fn sync_data(&mut self) -> io::Result<()> {
        File::sync_data(self)
    }
}

impl<T: FileSink + ?Sized> FileSink for Box<T> {
    fn write_all_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()> {
        (**self).write_all_at(offset, bytes)
    }
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        (**self).set_len(len)
    }
    fn sync_data(&mut self) -> io::Result<()> {
        (**self).sync_data()
    }
}

/// Chunk compression as the MCAP spec names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LiveCompression {
    /// `""`: records stored as they are.
    None,
    /// `"lz4"`: one LZ4 frame per chunk, at the given level (0 = liblz4's default, fast).
    Lz4 { level: u32 },
    /// `"zstd"`: one Zstandard frame per chunk, at the given level.
    Zstd { level: i32 },
}

impl LiveCompression {
    fn name(self) -> &'static str {
        match self {
            LiveCompression::None => "",
            LiveCompression::Lz4 { .. } => "lz4",
            LiveCompression::Zstd { .. } => "zstd",
        }
    }
}

/// Which trailer a file ends with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrailerKind {
    /// Written after a chunk while recording: the file was never closed.
    Live,
    /// Written by [`LiveMcapWriter::finish`] (or any writer that emits summary offsets).
    Final,
}

impl TrailerKind {
    /// The kind a footer says: the live trailer has no summary offsets.
    pub fn of_footer(footer: &Footer) -> TrailerKind {
        if footer.summary_offset_start == 0 {
            TrailerKind::Live
        } else {
            TrailerKind::Final
        }
    }
}

/// Messages of a chunk, per channel: what a flush wrote or lost.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChunkCounts {
    pub per_channel: BTreeMap<u16, u64>,
}

impl ChunkCounts {
    /// Messages on `channel`.
    pub fn on(&self, channel: u16) -> u64 {
        self.per_channel.get(&channel).copied().unwrap_or(0)
    }
    /// All messages.
    pub fn total(&self) -> u64 {
        self.per_channel.values().sum()
    }
}

/// A flush that could not write its chunk: the file was put back to its previous valid state
/// (if `repaired`), the chunk's messages are lost.
#[derive(Debug)]
pub struct FlushError {
    pub source: io::Error,
    pub lost: ChunkCounts,
    /// The previous trailer was written back and the file truncated to it.
    pub repaired: bool,
}

/// The chunk being built in memory.
#[derive(Default)]
struct OpenChunk {
    records: Vec<u8>,
    index: BTreeMap<u16, Vec<MessageIndexEntry>>,
    counts: ChunkCounts,
    start: u64,
    end: u64,
}

impl OpenChunk {
    fn has_messages(&self) -> bool {
        !self.counts.per_channel.is_empty()
    }
}

fn put_record<T>(out: &mut Vec<u8>, opcode: u8, rec: &T)
where
    T: for<'a> BinWrite<Args<'a> = ()>,
{
    out.push(opcode);
    let len_at = out.len();
    out.extend_from_slice(&[0; 8]);
    let start = out.len();
    let mut c = Cursor::new(&mut *out);
    c.set_position(start as u64);
    // Writing into a Vec cannot fail.
    rec.write_le(&mut c).expect("serialising into memory");
    let len = (out.len() - start) as u64;
    out[len_at..len_at + 8].copy_from_slice(&len.to_le_bytes());
}

fn put_schema(out: &mut Vec<u8>, header: &SchemaHeader, data: &[u8]) {
    let mut h = Cursor::new(Vec::new());
    header.write_le(&mut h).expect("serialising into memory");
    let h = h.into_inner();
    out.push(op::SCHEMA);
    out.extend_from_slice(&((h.len() + 4 + data.len()) as u64).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

/// The writer. One per file; not thread-safe by itself (the recorder owns it).
pub struct LiveMcapWriter<S: FileSink> {
    sink: S,
    compression: LiveCompression,
    emit_message_indexes: bool,
    zstd: Option<zstd::bulk::Compressor<'static>>,
    /// End of the data section written so far (where the trailer starts).
    data_end: u64,
    /// CRC32 of the data section so far.
    data_crc: crc32fast::Hasher,
    /// The trailer currently on disk after `data_end` (for repairs).
    trailer: Vec<u8>,
    schemas: Vec<(SchemaHeader, Vec<u8>)>,
    channels: Vec<Channel>,
    chunk_indexes: Vec<ChunkIndex>,
    metadata_indexes: Vec<MetadataIndex>,
    stats: Statistics,
    chunk: OpenChunk,
    /// Top-level records waiting to be written (schemas/channels/metadata added before any
    /// message of the open chunk).
    pending_top: Vec<u8>,
    scratch: Vec<u8>,
    finished: bool,
}

impl<S: FileSink> LiveMcapWriter<S> {
    /// Start a file: magic, header, and an (empty) trailer, written at once.
    pub fn create(
        mut sink: S,
        library: &str,
        compression: LiveCompression,
        emit_message_indexes: bool,
    ) -> io::Result<Self> {
        let mut head = MAGIC.to_vec();
        put_record(
            &mut head,
            op::HEADER,
            &Header {
                profile: String::new(),
                library: library.to_string(),
            },
        );
        let mut w = LiveMcapWriter {
            compression,
            emit_message_indexes,
            zstd: None,
            data_end: 0,
            data_crc: crc32fast::Hasher::new(),
            trailer: Vec::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            stats: Statistics::default(),
            chunk: OpenChunk::default(),
            pending_top: head,
            scratch: Vec::new(),
            finished: false,
            sink: {
                sink.set_len(0)?;
                sink
            },
        };
        w.write_pending(TrailerKind::Live)?;
        Ok(w)
    }

    /// Bytes of the file as the last successful write left it (data + trailer).
    pub fn file_len(&self) -> u64 {
        self.data_end + self.trailer.len() as u64
    }

    /// Uncompressed bytes in the open chunk.
    pub fn open_chunk_bytes(&self) -> usize {
        self.chunk.records.len()
    }

    /// Messages in the open chunk (not yet on disk).
    pub fn open_chunk_counts(&self) -> &ChunkCounts {
        &self.chunk.counts
    }

    /// The sink, e.g. to `fstat` or `fsync` it.
    pub fn sink_mut(&mut self) -> &mut S {
        &mut self.sink
    }

    /// Add a top-level metadata record (written at the next flush, before the chunk).
    pub fn write_metadata(&mut self, m: &Metadata) {
        let offset = self.data_end + self.pending_top.len() as u64;
        let before = self.pending_top.len();
        put_record(&mut self.pending_top, op::METADATA, m);
        self.metadata_indexes.push(MetadataIndex {
            offset,
            length: (self.pending_top.len() - before) as u64,
            name: m.name.clone(),
        });
        self.stats.metadata_count += 1;
    }

    /// Add a schema (id from 1 up); it is written at top level before the next chunk (so a
    /// failed chunk write cannot lose it) and repeated in every trailer.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> u16 {
        let id = self.schemas.len() as u16 + 1;
        let header = SchemaHeader {
            id,
            name: name.to_string(),
            encoding: encoding.to_string(),
        };
        put_schema(&mut self.pending_top, &header, data);
        self.schemas.push((header, data.to_vec()));
        self.stats.schema_count += 1;
        id
    }

    /// Add a channel (id from 0 up), like [`Self::add_schema`].
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> u16 {
        let id = self.channels.len() as u16;
        let c = Channel {
            id,
            schema_id,
            topic: topic.to_string(),
            message_encoding: message_encoding.to_string(),
            metadata: metadata.clone(),
        };
        put_record(&mut self.pending_top, op::CHANNEL, &c);
        self.channels.push(c);
        self.stats.channel_count += 1;
        id
    }

    /// Add a message to the open chunk (in memory; on disk at the next [`Self::flush`]).
    pub fn write_message(&mut self, header: &MessageHeader, data: &[u8]) {
        let c = &mut self.chunk;
        let offset = c.records.len() as u64;
        c.records.push(op::MESSAGE);
        c.records
            .extend_from_slice(&(22 + data.len() as u64).to_le_bytes());
        c.records
            .extend_from_slice(&header.channel_id.to_le_bytes());
        c.records.extend_from_slice(&header.sequence.to_le_bytes());
        c.records.extend_from_slice(&header.log_time.to_le_bytes());
        c.records
            .extend_from_slice(&header.publish_time.to_le_bytes());
        c.records.extend_from_slice(data);
        if c.has_messages() {
            c.start = c.start.min(header.log_time);
            c.end = c.end.max(header.log_time);
        } else {
            c.start = header.log_time;
            c.end = header.log_time;
        }
        *c.counts.per_channel.entry(header.channel_id).or_insert(0) += 1;
        if self.emit_message_indexes {
            c.index
                .entry(header.channel_id)
                .or_default()
                .push(MessageIndexEntry {
                    log_time: header.log_time,
                    offset,
                });
        }
    }

    fn compress(&mut self) -> io::Result<()> {
        let src = &self.chunk.records;
        self.scratch.clear();
        match self.compression {
            LiveCompression::None => self.scratch.extend_from_slice(src),
            LiveCompression::Lz4 { level } => {
                let mut enc = lz4::EncoderBuilder::new()
                    .level(level)
                    .block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum)
                    .build(std::mem::take(&mut self.scratch))?;
                io::Write::write_all(&mut enc, src)?;
                let (out, r) = enc.finish();
                r?;
                self.scratch = out;
            }
            LiveCompression::Zstd { level } => {
                if self.zstd.is_none() {
                    self.zstd = Some(zstd::bulk::Compressor::new(level)?);
                }
                let z = self.zstd.as_mut().expect("just created");
                self.scratch = z.compress(src)?;
            }
        }
        Ok(())
    }

    /// The chunk record and its message indexes, for a chunk starting at file offset `at`.
    fn chunk_bytes(&mut self, at: u64) -> io::Result<(Vec<u8>, ChunkIndex)> {
        self.compress()?;
        let header = ChunkHeader {
            message_start_time: self.chunk.start,
            message_end_time: self.chunk.end,
            uncompressed_size: self.chunk.records.len() as u64,
            uncompressed_crc: crc32fast::hash(&self.chunk.records),
            compression: self.compression.name().to_string(),
            compressed_size: self.scratch.len() as u64,
        };
        let mut h = Cursor::new(Vec::new());
        header.write_le(&mut h).expect("serialising into memory");
        let h = h.into_inner();
        let mut out = Vec::with_capacity(9 + h.len() + self.scratch.len() + 64);
        out.push(op::CHUNK);
        out.extend_from_slice(&((h.len() + self.scratch.len()) as u64).to_le_bytes());
        out.extend_from_slice(&h);
        out.extend_from_slice(&self.scratch);
        let chunk_length = out.len() as u64;
        let mut offsets = BTreeMap::new();
        for (&channel_id, entries) in &self.chunk.index {
            offsets.insert(channel_id, at + out.len() as u64);
            put_record(
                &mut out,
                op::MESSAGE_INDEX,
                &MessageIndex {
                    channel_id,
                    records: entries.clone(),
                },
            );
        }
        let index = ChunkIndex {
            message_start_time: header.message_start_time,
            message_end_time: header.message_end_time,
            chunk_start_offset: at,
            chunk_length,
            message_index_offsets: offsets,
            message_index_length: out.len() as u64 - chunk_length,
            compression: header.compression,
            compressed_size: header.compressed_size,
            uncompressed_size: header.uncompressed_size,
        };
        Ok((out, index))
    }

    /// DataEnd, summary and footer for a data section ending at `data_end` with CRC `crc`.
    fn trailer_bytes(&self, data_end: u64, crc: u32, kind: TrailerKind) -> Vec<u8> {
        let mut t = Vec::with_capacity(256 + 100 * self.chunk_indexes.len());
        put_record(
            &mut t,
            op::DATA_END,
            &DataEnd {
                data_section_crc: crc,
            },
        );
        let summary_start = data_end + t.len() as u64;
        let mut groups: Vec<(u8, u64, u64)> = Vec::new();
        let mut group = |t: &mut Vec<u8>, opcode: u8, f: &mut dyn FnMut(&mut Vec<u8>)| {
            let start = t.len();
            f(t);
            if t.len() > start {
                groups.push((opcode, data_end + start as u64, (t.len() - start) as u64));
            }
        };
        group(&mut t, op::SCHEMA, &mut |t| {
            for (h, d) in &self.schemas {
                put_schema(t, h, d);
            }
        });
        group(&mut t, op::CHANNEL, &mut |t| {
            for c in &self.channels {
                put_record(t, op::CHANNEL, c);
            }
        });
        group(&mut t, op::STATISTICS, &mut |t| {
            put_record(t, op::STATISTICS, &self.stats)
        });
        group(&mut t, op::CHUNK_INDEX, &mut |t| {
            for ci in &self.chunk_indexes {
                put_record(t, op::CHUNK_INDEX, ci);
            }
        });
        group(&mut t, op::METADATA_INDEX, &mut |t| {
            for mi in &self.metadata_indexes {
                put_record(t, op::METADATA_INDEX, mi);
            }
        });
        let summary_offset_start = match kind {
            TrailerKind::Live => 0,
            TrailerKind::Final => {
                let s = data_end + t.len() as u64;
                for (group_opcode, group_start, group_length) in groups {
                    put_record(
                        &mut t,
                        op::SUMMARY_OFFSET,
                        &SummaryOffset {
                            group_opcode,
                            group_start,
                            group_length,
                        },
                    );
                }
                s
            }
        };
        let summary_from = (summary_start - data_end) as usize;
        t.push(op::FOOTER);
        t.extend_from_slice(&20u64.to_le_bytes());
        t.extend_from_slice(&summary_start.to_le_bytes());
        t.extend_from_slice(&summary_offset_start.to_le_bytes());
        let summary_crc = crc32fast::hash(&t[summary_from..]);
        t.extend_from_slice(&summary_crc.to_le_bytes());
        t.extend_from_slice(MAGIC);
        t
    }

    /// Write pending top-level records and the open chunk (if it holds messages) with a fresh
    /// trailer of `kind`, in one positional write over the old trailer.
    fn write_pending(&mut self, kind: TrailerKind) -> io::Result<()> {
        let mut data = std::mem::take(&mut self.pending_top);
        let chunk_at = self.data_end + data.len() as u64;
        let mut index = None;
        if !self.chunk.records.is_empty() {
            let (bytes, ci) = match self.chunk_bytes(chunk_at) {
                Ok(x) => x,
                Err(e) => {
                    self.pending_top = data;
                    return Err(e);
                }
            };
            data.extend_from_slice(&bytes);
            index = Some(ci);
        }
        let new_end = self.data_end + data.len() as u64;
        let mut crc = self.data_crc.clone();
        crc.update(&data);
        // The trailer already counts this chunk.
        let counts = self.chunk.counts.clone();
        let (start, end) = (self.chunk.start, self.chunk.end);
        let old_stats = self.stats.clone();
        if let Some(ci) = &index {
            self.chunk_indexes.push(ci.clone());
            self.note_chunk_stats(&counts, start, end);
        }
        let trailer = self.trailer_bytes(new_end, crc.clone().finalize(), kind);
        let old_len = self.file_len();
        data.extend_from_slice(&trailer);
        let r = self.sink.write_all_at(self.data_end, &data).and_then(|()| {
            let len = new_end + trailer.len() as u64;
            if len < old_len {
                self.sink.set_len(len)
            } else {
                Ok(())
            }
        });
        if let Err(e) = r {
            if index.is_some() {
                self.chunk_indexes.pop();
            }
            self.stats = old_stats;
            data.truncate((chunk_at - self.data_end) as usize);
            self.pending_top = data;
            return Err(e);
        }
        self.data_end = new_end;
        self.data_crc = crc;
        self.trailer = trailer;
        self.chunk.records.clear();
        self.chunk.index.clear();
        self.chunk.counts = ChunkCounts::default();
        Ok(())
    }

    fn note_chunk_stats(&mut self, counts: &ChunkCounts, start: u64, end: u64) {
        let s = &mut self.stats;
        if counts.total() > 0 {
            if s.message_count == 0 {
                s.message_start_time = start;
                s.message_end_time = end;
            } else {
                s.message_start_time = s.message_start_time.min(start);
                s.message_end_time = s.message_end_time.max(end);
            }
        }
        s.message_count += counts.total();
        s.chunk_count += 1;
        for (&ch, &n) in &counts.per_channel {
            *s.channel_message_counts.entry(ch).or_insert(0) += n;
        }
    }

    /// Put the previous trailer back after a failed write and cut the file after it.
    fn repair(&mut self) -> bool {
        let ok = self
            .sink
            .write_all_at(self.data_end, &self.trailer)
            .and_then(|()| self.sink.set_len(self.file_len()));
        ok.is_ok()
    }

    /// Write the open chunk (and pending top-level records) with a live trailer. On error the
    /// chunk's messages are dropped (counted in the error) and the file is put back to what
    /// the last successful flush left, so it stays valid up to its last complete chunk.
    pub fn flush(&mut self) -> Result<ChunkCounts, FlushError> {
        assert!(!self.finished, "flush after finish");
        if self.pending_top.is_empty() && self.chunk.records.is_empty() {
            return Ok(ChunkCounts::default());
        }
        let counts = self.chunk.counts.clone();
        match self.write_pending(TrailerKind::Live) {
            Ok(()) => Ok(counts),
            Err(source) => {
                let lost = std::mem::take(&mut self.chunk.counts);
                self.chunk.records.clear();
                self.chunk.index.clear();
                let repaired = self.repair();
                Err(FlushError {
                    source,
                    lost,
                    repaired,
                })
            }
        }
    }

    /// Write the open chunk with the final trailer (summary offsets) and `fsync`. On error the
    /// file keeps its last live trailer (repaired as in [`Self::flush`]).
    pub fn finish(&mut self) -> Result<ChunkCounts, FlushError> {
        let counts = self.chunk.counts.clone();
        let r = self
            .write_pending(TrailerKind::Final)
            .and_then(|()| self.sink.sync_data());
        match r {
            Ok(()) => {
                self.finished = true;
                Ok(counts)
            }
            Err(source) => {
                let lost = std::mem::take(&mut self.chunk.counts);
                self.chunk.records.clear();
                self.chunk.index.clear();
                let repaired = self.repair();
                Err(FlushError {
                    source,
                    lost,
                    repaired,
                })
            }
        }
    }
}
