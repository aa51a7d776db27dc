//! The thin reader: [`read_events`] and its stream variants open the input and hand it to the
//! event state machine (`events::EventStream`); [`EventReader`] drives it and logs
//! what it reports (damage as warnings, undecodable messages at debug level).

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::Metadata;

use super::damage::ReadDamage;
use super::error::RecordError;
use super::events::{EventStream, MessageTap, RecordedEvent};
use super::input::{check_magic, open_past_magic, Input, SeekFrom0};
use crate::event::{DiagnosticKind, Sample, SourceEvent};

/// The most samples [`EventReader::for_each_run`] hands over in one run (20 kB of samples).
pub const SAMPLE_RUN: usize = 256;

/// A piece of a recording's events, in file order ([`EventReader::for_each_run`]).
#[derive(Debug, Clone, Copy)]
pub enum ReadItem<'a> {
    /// Consecutive samples (at least one).
    Samples(&'a [Sample]),
    /// Any one event (a sample too).
    Event(&'a RecordedEvent),
}

/// Iterator over the events of a recording (see [`read_events`]): the event state machine
/// (`events::EventStream`) plus the logging of what it reports.
pub struct EventReader {
    stream: EventStream,
    /// Damage entries logged so far.
    damage_logged: usize,
    /// Undecodable messages logged so far.
    undecodable_logged: u64,
}

impl EventReader {
    fn new(path: PathBuf, input: Input, file_len: u64) -> EventReader {
        EventReader {
            stream: EventStream::new(path, input, file_len),
            damage_logged: 0,
            undecodable_logged: 0,
        }
    }

    /// Messages that could not be decoded or were on unknown topics (counted, skipped).
    pub fn skipped(&self) -> u64 {
        self.stream.skipped()
    }

    /// What could not be read so far (truncation, skipped chunks), in file order.
    pub fn damage(&self) -> &[ReadDamage] {
        self.stream.damage()
    }

    /// Make any damage an error that ends the reading (`--strict`), as it was before
    /// damaged files were read past.
    pub fn strict(self, strict: bool) -> Self {
        EventReader {
            stream: self.stream.strict(strict),
            ..self
        }
    }

    /// Hand every message to `tap` instead of decoding it (see `events::MessageTap`).
    pub(super) fn with_tap(self, tap: Box<dyn MessageTap>) -> Self {
        EventReader {
            stream: self.stream.with_tap(tap),
            ..self
        }
    }

    /// The tap given to [`Self::with_tap`], taken back.
    pub(super) fn take_tap(&mut self) -> Option<Box<dyn MessageTap>> {
        self.stream.take_tap()
    }

    /// Top-level metadata records read so far (all of them once the reader is at the end).
    pub fn metadata(&self) -> &[Metadata] {
        self.stream.metadata()
    }

    /// Call `f` on every event, in file order, and return the first error (after which there
    /// are no events). What iterating does, faster: samples are decoded in a tight loop over
    /// each chunk and handed to `f` by reference, not moved through `Option<Result<..>>`.
    pub fn for_each_event(&mut self, mut f: impl FnMut(&RecordedEvent)) -> Result<(), RecordError> {
        loop {
            while let Some(s) = self.stream.next_sample() {
                f(&RecordedEvent::Source(SourceEvent::Sample(s)));
            }
            match self.next_other() {
                Some(Ok(ev)) => f(&ev),
                Some(Err(e)) => return Err(e),
                None => return Ok(()),
            }
        }
    }

    /// [`Self::for_each_event`] with the samples in runs: each stretch of consecutive sample
    /// records inside a chunk (up to [`SAMPLE_RUN`]) is decoded into one buffer and handed to
    /// `f` as [`ReadItem::Samples`]; every other event (and a chunk's first sample, which the
    /// slow path decodes) as [`ReadItem::Event`]. The events, in order, are exactly those of
    /// [`Self::for_each_event`].
    pub fn for_each_run(&mut self, mut f: impl FnMut(ReadItem<'_>)) -> Result<(), RecordError> {
        let mut run: Vec<Sample> = Vec::with_capacity(SAMPLE_RUN);
        loop {
            run.clear();
            while run.len() < SAMPLE_RUN {
                match self.stream.next_sample() {
                    Some(s) => run.push(s),
                    None => break,
                }
            }
            if !run.is_empty() {
                f(ReadItem::Samples(&run));
                if run.len() == SAMPLE_RUN {
                    continue;
                }
            }
            match self.next_other() {
                Some(Ok(ev)) => f(ReadItem::Event(&ev)),
                Some(Err(e)) => return Err(e),
                None => return Ok(()),
            }
        }
    }

    /// The state machine's slow path, then the log lines for what it found: each new damage
    /// and a recording never closed as a warning, undecodable messages at debug level.
    fn next_other(&mut self) -> Option<Result<RecordedEvent, RecordError>> {
        let item = self.stream.next_other();
        if let Some(Ok(RecordedEvent::Source(SourceEvent::Diagnostic(d)))) = &item {
            if d.kind == DiagnosticKind::NotClosed {
                tracing::warn!("{}", d.detail);
            }
        }
        let damage = self.stream.damage();
        if damage.len() > self.damage_logged {
            let file = self.stream.path().display();
            for d in &damage[self.damage_logged..] {
                tracing::warn!(file = %file, "{d}");
            }
            self.damage_logged = damage.len();
        }
        let (undecodable, channel) = self.stream.undecodable();
        if undecodable > self.undecodable_logged {
            let count = undecodable - self.undecodable_logged;
            tracing::debug!(channel, count, "skipped undecodable message");
            self.undecodable_logged = undecodable;
        }
        item
    }
}

impl Iterator for EventReader {
    type Item = Result<RecordedEvent, RecordError>;

    /// Inlined into the caller's loop: the common case, the next record of the current chunk
    /// being a sample, then costs no call and no copy of the event.
    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        match self.stream.next_sample() {
            Some(s) => Some(Ok(RecordedEvent::Source(SourceEvent::Sample(s)))),
            None => self.next_other(),
        }
    }
}

/// Events of a recording in file order: samples, markers, diagnostics and results.
///
/// Reads complete and truncated files alike; on a truncated file the last item is
/// `Err(RecordError::Truncated { valid_end, .. })` naming where the readable part ends.
/// Memory is bounded by one chunk (compressed and decompressed).
pub fn read_events(path: &Path) -> Result<EventReader, RecordError> {
    let file = open_past_magic(path)?;
    let file_len = file.metadata().map_err(|e| RecordError::io(path, e))?.len();
    Ok(EventReader::new(
        path.to_path_buf(),
        Input::File(file),
        file_len,
    ))
}

/// [`read_events`] on any byte stream, read once front to back (an object-store response, a
/// pipe): records the reader does not need are read and dropped. A damaged record header
/// ends the reading as a truncation (a file is searched for the next chunk; a stream cannot
/// go back). `name` stands for the stream in errors; a truncation's `file_len` is the number
/// of bytes read up to the cut.
pub fn read_events_from(
    reader: impl Read + Send + 'static,
    name: impl Into<PathBuf>,
) -> Result<EventReader, RecordError> {
    let name = name.into();
    let mut input = Input::Stream(Box::new(reader));
    check_magic(&mut input, &name)?;
    Ok(EventReader::new(name, input, u64::MAX))
}

/// [`read_events`] on a seekable stream of fixed length (in-memory bytes, a ranged object
/// reader): as a file, records the reader does not need are seeked past and damage is read
/// past. Reads from the stream's current position.
pub fn read_events_from_seekable(
    mut reader: impl Read + Seek + Send + 'static,
    name: impl Into<PathBuf>,
) -> Result<EventReader, RecordError> {
    let name = name.into();
    let io_err = |e| RecordError::io(&name, e);
    let start = reader.stream_position().map_err(io_err)?;
    let end = reader.seek(SeekFrom::End(0)).map_err(io_err)?;
    reader.seek(SeekFrom::Start(start)).map_err(io_err)?;
    let len = end.saturating_sub(start);
    let mut input = Input::Seekable {
        inner: Box::new(SeekFrom0 {
            inner: reader,
            start,
        }),
        len,
    };
    check_magic(&mut input, &name)?;
    Ok(EventReader::new(name, input, len))
}

#[cfg(test)]
mod tests;
