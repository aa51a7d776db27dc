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
//! Memory stays flat however long the file gets: the chunk index records (one per flush, ~90 B
//! each: ~320 kB for an hour at one flush a second) are written once, as they are made, to an
//! unnamed temporary file next to the recording ([`spill_file_in`]) and copied from it into
//! every trailer in 64 KiB pieces, instead of being kept (and re-serialised) in memory.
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
use std::os::unix::fs::FileExt;
use std::path::Path;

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

/// An unnamed temporary file in `dir` (`O_TMPFILE`; on a filesystem without it, a named file
/// removed at once): where a [`LiveMcapWriter`] keeps its chunk index records. It disappears
/// with the writer, and with the process after a crash (the trailer on disk has them all).
pub fn spill_file_in(dir: &Path) -> io::Result<File> {
    use std::os::unix::ffi::OsStrExt;
    use std::os::unix::io::FromRawFd;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes())
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
    // SAFETY: a valid NUL-terminated path; the returned descriptor is owned by the File.
    let fd = unsafe {
        libc::open(
            c.as_ptr(),
            libc::O_TMPFILE | libc::O_RDWR | libc::O_CLOEXEC,
            0o600,
        )
    };
    if fd >= 0 {
        return Ok(unsafe { File::from_raw_fd(fd) });
    }
    for n in 0u32.. {
        let path = dir.join(format!(
            ".springride-chunk-index-{}-{n}.tmp",
            std::process::id()
        ));
        match std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(f) => {
                std::fs::remove_file(&path)?;
                return Ok(f);
            }
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists && n < 1000 => continue,
            Err(e) => return Err(e),
        }
    }
    unreachable!("the loop returns")
}

/// The chunk index records written so far (serialised, in file order) in a spill file, with
/// their CRC32 state: everything the next trailer needs of them, in constant memory.
struct ChunkIndexSpill {
    file: File,
    /// Bytes of committed records (later bytes are a record whose chunk is being written).
    len: u64,
    crc: crc32fast::Hasher,
}

/// Bytes copied per read from the spill file.
const SPILL_COPY: usize = 64 * 1024;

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

/// The optional xxHash-32 checksums of an LZ4 frame (LZ4 frame format, `lz4_Frame_format.md`:
/// the FLG byte's B.Checksum and C.Checksum bits).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Lz4Checksums {
    /// A checksum after every block's data.
    pub block: bool,
    /// A checksum of the whole decoded content after the end mark.
    pub content: bool,
}

/// `src` as one LZ4 frame (liblz4 through the `lz4` crate's [`lz4::Encoder`]) at `level`
/// (0 = liblz4's default, fast) with `checksums`, written into `out` after its existing bytes
/// (pass a cleared buffer to reuse its allocation). The recorder's chunks are such frames
/// without checksums.
pub fn lz4_frame(
    src: &[u8],
    level: u32,
    checksums: Lz4Checksums,
    out: Vec<u8>,
) -> io::Result<Vec<u8>> {
    let mut enc = lz4::EncoderBuilder::new()
        .level(level)
        .block_checksum(if checksums.block {
            lz4::liblz4::BlockChecksum::BlockChecksumEnabled
        } else {
            lz4::liblz4::BlockChecksum::NoBlockChecksum
        })
        .checksum(if checksums.content {
            lz4::ContentChecksum::ChecksumEnabled
        } else {
            lz4::ContentChecksum::NoChecksum
        })
        .build(out)?;
    io::Write::write_all(&mut enc, src)?;
    let (out, r) = enc.finish();
    r.map(|()| out)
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
    /// Length of the trailer currently on disk after `data_end`.
    trailer_len: u64,
    schemas: Vec<(SchemaHeader, Vec<u8>)>,
    channels: Vec<Channel>,
    chunk_indexes: ChunkIndexSpill,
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
    /// Start a file: magic, header, and an (empty) trailer, written at once. `spill` holds the
    /// chunk index records (an empty scratch file, e.g. [`spill_file_in`]).
    pub fn create(
        mut sink: S,
        spill: File,
        library: &str,
        compression: LiveCompression,
        emit_message_indexes: bool,
    ) -> io::Result<Self> {
        spill.set_len(0)?;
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
            trailer_len: 0,
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk_indexes: ChunkIndexSpill {
                file: spill,
                len: 0,
                crc: crc32fast::Hasher::new(),
            },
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
        self.data_end + self.trailer_len
    }

    /// Bytes of memory the writer holds (buffer capacities, schemas, channels, indexes): bounded
    /// by the largest chunk and the schemas, whatever the number of chunks written.
    pub fn memory_bytes(&self) -> usize {
        let index: usize = self
            .chunk
            .index
            .values()
            .map(|v| v.capacity() * std::mem::size_of::<MessageIndexEntry>())
            .sum();
        self.pending_top.capacity()
            + self.chunk.records.capacity()
            + index
            + self.scratch.capacity()
            + self
                .schemas
                .iter()
                .map(|(h, d)| h.name.len() + h.encoding.len() + d.capacity())
                .sum::<usize>()
            + self
                .channels
                .iter()
                .map(|c| c.topic.len() + c.message_encoding.len() + 64)
                .sum::<usize>()
            + self
                .metadata_indexes
                .iter()
                .map(|m| m.name.capacity() + 16)
                .sum::<usize>()
            + self.stats.channel_message_counts.len() * 16
    }

    /// Chunk index records written so far (in the spill file).
    pub fn chunk_index_bytes(&self) -> u64 {
        self.chunk_indexes.len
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
                // No xxHash checksums in the frame: the chunk's CRC32 covers the same bytes
                // (and readers that find a content checksum in an older file verify it).
                let scratch = std::mem::take(&mut self.scratch);
                self.scratch = lz4_frame(src, level, Lz4Checksums::default(), scratch)?;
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

    /// DataEnd, summary and footer for a data section ending at `data_end` with CRC `crc`, in
    /// two parts around the chunk index records (the first `ci_len` bytes of the spill file,
    /// with CRC state `ci_crc`): `head` (Data End, schemas, channels, statistics) and `tail`
    /// (metadata indexes, summary offsets, footer, magic).
    fn trailer_parts(
        &self,
        data_end: u64,
        crc: u32,
        ci_len: u64,
        ci_crc: &crc32fast::Hasher,
        kind: TrailerKind,
    ) -> (Vec<u8>, Vec<u8>) {
        let mut t = Vec::with_capacity(256);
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
        let head_len = t.len() as u64;
        if ci_len > 0 {
            groups.push((op::CHUNK_INDEX, data_end + head_len, ci_len));
        }
        // Offsets in the tail are file offsets past the chunk index records.
        let tail_at = data_end + head_len + ci_len;
        let mut u = Vec::with_capacity(256);
        let start = u.len();
        for mi in &self.metadata_indexes {
            put_record(&mut u, op::METADATA_INDEX, mi);
        }
        if u.len() > start {
            groups.push((
                op::METADATA_INDEX,
                tail_at + start as u64,
                (u.len() - start) as u64,
            ));
        }
        let summary_offset_start = match kind {
            TrailerKind::Live => 0,
            TrailerKind::Final => {
                let s = tail_at + u.len() as u64;
                for (group_opcode, group_start, group_length) in groups {
                    put_record(
                        &mut u,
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
        u.push(op::FOOTER);
        u.extend_from_slice(&20u64.to_le_bytes());
        u.extend_from_slice(&summary_start.to_le_bytes());
        u.extend_from_slice(&summary_offset_start.to_le_bytes());
        // The summary CRC runs from the summary start through the footer's offsets (spec):
        // head (after Data End), the chunk index records, the tail so far.
        let summary_from = (summary_start - data_end) as usize;
        let mut h = crc32fast::Hasher::new();
        h.update(&t[summary_from..]);
        h.combine(ci_crc);
        h.update(&u);
        u.extend_from_slice(&h.finalize().to_le_bytes());
        u.extend_from_slice(MAGIC);
        (t, u)
    }

    /// Write `prefix` (top-level records and a chunk) at `self.data_end`, then a trailer of
    /// `kind` for a data section ending at `data_end` with CRC `crc`, holding the first
    /// `ci_len` bytes of chunk index records. Truncates the file if it got shorter. Returns the
    /// trailer's length. `prefix` comes back as it was given.
    fn write_with_trailer(
        &mut self,
        prefix: &mut Vec<u8>,
        data_end: u64,
        crc: u32,
        ci_len: u64,
        ci_crc: &crc32fast::Hasher,
        kind: TrailerKind,
    ) -> io::Result<u64> {
        let (head, tail) = self.trailer_parts(data_end, crc, ci_len, ci_crc, kind);
        let old_len = self.file_len();
        let prefix_len = prefix.len();
        prefix.extend_from_slice(&head);
        let r = self.sink.write_all_at(self.data_end, prefix);
        prefix.truncate(prefix_len);
        r?;
        let mut at = data_end + head.len() as u64;
        let mut buf = vec![0u8; SPILL_COPY.min(ci_len as usize)];
        let mut from = 0u64;
        while from < ci_len {
            let n = SPILL_COPY.min((ci_len - from) as usize);
            self.chunk_indexes.file.read_exact_at(&mut buf[..n], from)?;
            self.sink.write_all_at(at, &buf[..n])?;
            from += n as u64;
            at += n as u64;
        }
        self.sink.write_all_at(at, &tail)?;
        let len = at + tail.len() as u64;
        if len < old_len {
            self.sink.set_len(len)?;
        }
        Ok(len - data_end)
    }

    /// Write pending top-level records and the open chunk (if it holds messages) with a fresh
    /// trailer of `kind` over the old trailer: the chunk, Data End and the summary up to the
    /// statistics in one positional write, then the chunk index records, then the rest.
    fn write_pending(&mut self, kind: TrailerKind) -> io::Result<()> {
        let mut data = std::mem::take(&mut self.pending_top);
        let top_len = data.len();
        let chunk_at = self.data_end + data.len() as u64;
        let mut record = None;
        if !self.chunk.records.is_empty() {
            let (bytes, ci) = match self.chunk_bytes(chunk_at) {
                Ok(x) => x,
                Err(e) => {
                    self.pending_top = data;
                    return Err(e);
                }
            };
            data.extend_from_slice(&bytes);
            let mut r = Vec::with_capacity(128);
            put_record(&mut r, op::CHUNK_INDEX, &ci);
            record = Some(r);
        }
        let new_end = self.data_end + data.len() as u64;
        let mut crc = self.data_crc.clone();
        crc.update(&data);
        // The trailer already counts this chunk.
        let counts = self.chunk.counts.clone();
        let (start, end) = (self.chunk.start, self.chunk.end);
        let old_stats = self.stats.clone();
        let mut ci_len = self.chunk_indexes.len;
        let mut ci_crc = self.chunk_indexes.crc.clone();
        let mut r = Ok(());
        if let Some(rec) = &record {
            self.note_chunk_stats(&counts, start, end);
            // Past the committed records: a failure leaves those as they were.
            r = FileExt::write_all_at(&self.chunk_indexes.file, rec, ci_len);
            ci_len += rec.len() as u64;
            ci_crc.update(rec);
        }
        let r = r.and_then(|()| {
            self.write_with_trailer(
                &mut data,
                new_end,
                crc.clone().finalize(),
                ci_len,
                &ci_crc,
                kind,
            )
        });
        let trailer_len = match r {
            Ok(n) => n,
            Err(e) => {
                self.stats = old_stats;
                data.truncate(top_len);
                self.pending_top = data;
                return Err(e);
            }
        };
        self.data_end = new_end;
        self.data_crc = crc;
        self.trailer_len = trailer_len;
        self.chunk_indexes.len = ci_len;
        self.chunk_indexes.crc = ci_crc;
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

    /// Put the previous (live) trailer back after a failed write and cut the file after it.
    fn repair(&mut self) -> bool {
        let crc = self.data_crc.clone().finalize();
        let ci_crc = self.chunk_indexes.crc.clone();
        let (end, ci_len) = (self.data_end, self.chunk_indexes.len);
        // The file may be longer than the last good state now: cut to what the trailer needs.
        let r = self
            .write_with_trailer(
                &mut Vec::new(),
                end,
                crc,
                ci_len,
                &ci_crc,
                TrailerKind::Live,
            )
            .and_then(|len| {
                self.trailer_len = len;
                self.sink.set_len(self.file_len())
            });
        r.is_ok()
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
            Err(source) => Err(self.drop_open_chunk(source)),
        }
    }

    /// After a failed write: drop the open chunk (its counts are what was lost) and put the
    /// last live trailer back ([`Self::repair`]).
    fn drop_open_chunk(&mut self, source: std::io::Error) -> FlushError {
        let lost = std::mem::take(&mut self.chunk.counts);
        self.chunk.records.clear();
        self.chunk.index.clear();
        let repaired = self.repair();
        FlushError {
            source,
            lost,
            repaired,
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
            Err(source) => Err(self.drop_open_chunk(source)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcap::records::Metadata;

    /// The summary CRC of a file as the MCAP spec defines it (from the summary start through
    /// the footer's offsets), computed here independently of the writer, and the footer's.
    fn summary_crcs(bytes: &[u8]) -> (u32, u32) {
        let footer = &bytes[bytes.len() - 8 - 29..bytes.len() - 8];
        assert_eq!(footer[0], op::FOOTER);
        let summary_start = u64::from_le_bytes(footer[9..17].try_into().unwrap()) as usize;
        let stored = u32::from_le_bytes(footer[25..29].try_into().unwrap());
        let crc_end = bytes.len() - 8 - 4;
        (crc32fast::hash(&bytes[summary_start..crc_end]), stored)
    }

    /// Thousands of flushes: the writer's memory stays where it was after 100 chunks (the
    /// chunk index records go to the spill file), and the live file is valid at the end — every
    /// chunk in its summary, the summary CRC right, every message readable; likewise finalised.
    #[test]
    fn memory_does_not_grow_with_the_number_of_chunks() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let file = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path)
            .unwrap();
        let spill = spill_file_in(dir.path()).unwrap();
        let mut w = LiveMcapWriter::create(
            file,
            spill,
            "test",
            LiveCompression::Zstd { level: 3 },
            true,
        )
        .unwrap();
        w.write_metadata(&Metadata {
            name: "m".into(),
            metadata: BTreeMap::new(),
        });
        let sid = w.add_schema("s", "jsonschema", b"{}");
        let ch = w.add_channel(sid, "/t", "json", &BTreeMap::new());
        const CHUNKS: u64 = 3000;
        let mut after_100 = 0;
        for chunk in 0..CHUNKS {
            for i in 0..10u64 {
                let t = 1_000_000 + chunk * 10 + i;
                let header = MessageHeader {
                    channel_id: ch,
                    sequence: 0,
                    log_time: t,
                    publish_time: t,
                };
                w.write_message(&header, format!("{{\"t\":{t}}}").as_bytes());
            }
            assert_eq!(w.flush().unwrap().total(), 10);
            if chunk == 99 {
                after_100 = w.memory_bytes();
            }
        }
        assert!(
            w.chunk_index_bytes() > CHUNKS * 60,
            "{}",
            w.chunk_index_bytes()
        );
        assert!(
            w.memory_bytes() <= after_100 + 1024,
            "memory grew from {after_100} to {} B over {CHUNKS} chunks",
            w.memory_bytes()
        );
        assert!(w.memory_bytes() < 16 * 1024, "{}", w.memory_bytes());
        for kind in [TrailerKind::Live, TrailerKind::Final] {
            if kind == TrailerKind::Final {
                w.finish().unwrap();
            }
            let bytes = std::fs::read(&path).unwrap();
            assert_eq!(bytes.len() as u64, w.file_len());
            let (computed, stored) = summary_crcs(&bytes);
            assert_eq!(computed, stored, "{kind:?}");
            let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
            assert_eq!(summary.chunk_indexes.len() as u64, CHUNKS, "{kind:?}");
            let stats = summary.stats.clone().expect("statistics");
            assert_eq!(stats.message_count, CHUNKS * 10);
            let mut n = 0u64;
            for m in mcap::MessageStream::new(&bytes).unwrap() {
                let m = m.unwrap();
                assert_eq!(m.log_time, 1_000_000 + n);
                n += 1;
            }
            assert_eq!(n, CHUNKS * 10);
            // Through the index: the last chunk's messages where its chunk index says.
            let last = summary.chunk_indexes.last().unwrap();
            let msgs: Vec<_> = summary
                .stream_chunk(&bytes, last)
                .unwrap()
                .map(|m| m.unwrap().log_time)
                .collect();
            assert_eq!(msgs.first(), Some(&(1_000_000 + (CHUNKS - 1) * 10)));
            let footer = mcap::read::footer(&bytes).unwrap();
            assert_eq!(TrailerKind::of_footer(&footer), kind);
        }
    }
}
