//! The readers' I/O: what an event reader reads ([`Input`]: a file, a seekable stream, or a
//! plain stream read once), opening a file past its magic, and the `mcap` crate's linear
//! message reader over a file ([`open_messages`], for `inspect` and the tests' oracle).

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use mcap::sans_io::LinearReaderOptions;

use super::error::RecordError;
use super::framing::{MAX_CHUNK, MCAP_MAGIC};

/// Open `path` and check the MCAP magic; the file is left positioned after it.
pub(super) fn open_past_magic(path: &Path) -> Result<File, RecordError> {
    let mut file = File::open(path).map_err(|e| RecordError::io(path, e))?;
    let mut magic = [0u8; 8];
    let n = read_up_to(&mut file, &mut magic).map_err(|e| RecordError::io(path, e))?;
    if n < 8 || &magic != MCAP_MAGIC {
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    Ok(file)
}

/// Open a linear message reader that tolerates a missing summary / end magic.
pub fn open_messages(path: &Path) -> Result<mcap::io::MessageReader<BufReader<File>>, RecordError> {
    let mut file = open_past_magic(path)?;
    file.seek(SeekFrom::Start(0))
        .map_err(|e| RecordError::io(path, e))?;
    Ok(mcap::io::MessageReader::new_with_options(
        BufReader::with_capacity(256 * 1024, file),
        // A chunk's (de)compressed length is input: without a limit a flipped length field
        // makes the mcap crate allocate it (30 GB seen by tests/fuzz_parsers.rs) and abort.
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_record_length_limit(MAX_CHUNK as usize),
    ))
}

pub(super) fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// What an [`EventReader`] reads: a file (its length re-read when a record seems to run past
/// it, as a file being recorded grows), a seekable stream of fixed length, or a plain stream
/// read once front to back (skipped records are read and dropped; damage past which the
/// reader would have to search ends the reading as a truncation).
pub(super) enum Input {
    File(File),
    Seekable {
        inner: Box<dyn ReadSeek + Send>,
        len: u64,
    },
    Stream(Box<dyn Read + Send>),
}

/// `Read + Seek`, as one trait object.
pub(super) trait ReadSeek: Read + Seek {}
impl<T: Read + Seek> ReadSeek for T {}

impl Read for Input {
    #[inline]
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Input::File(f) => f.read(buf),
            Input::Seekable { inner, .. } => inner.read(buf),
            Input::Stream(r) => r.read(buf),
        }
    }
}

impl Seek for Input {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match self {
            Input::File(f) => f.seek(pos),
            Input::Seekable { inner, .. } => inner.seek(pos),
            Input::Stream(_) => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "the stream cannot seek",
            )),
        }
    }
}

impl Input {
    /// The length of the input as of now (a file's is re-read: it may be growing), if known.
    pub(super) fn len(&self) -> io::Result<Option<u64>> {
        Ok(match self {
            Input::File(f) => Some(f.metadata()?.len()),
            Input::Seekable { len, .. } => Some(*len),
            Input::Stream(_) => None,
        })
    }

    pub(super) fn is_stream(&self) -> bool {
        matches!(self, Input::Stream(_))
    }
}

/// A seekable stream whose offsets count from `start` (where the recording begins).
pub(super) struct SeekFrom0<R> {
    pub(super) inner: R,
    pub(super) start: u64,
}

impl<R: Read> Read for SeekFrom0<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.inner.read(buf)
    }
}

impl<R: Seek> Seek for SeekFrom0<R> {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        let pos = match pos {
            SeekFrom::Start(n) => SeekFrom::Start(n + self.start),
            other => other,
        };
        Ok(self.inner.seek(pos)?.saturating_sub(self.start))
    }
}

pub(super) fn check_magic(input: &mut Input, name: &Path) -> Result<(), RecordError> {
    let mut magic = [0u8; 8];
    let n = read_up_to(input, &mut magic).map_err(|e| RecordError::io(name, e))?;
    if n < 8 || &magic != MCAP_MAGIC {
        return Err(RecordError::NotMcap {
            path: name.to_path_buf(),
        });
    }
    Ok(())
}
