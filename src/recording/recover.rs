//! `springride recover`: rewrite a truncated recording as a complete, indexed MCAP file.
//!
//! Every message that can be read is copied with its channel, schema, sequence and times:
//! the event reader first finds what cannot be read (a cut end, chunks failing their CRC or
//! decompression, unreadable bytes), then the crate's linear reader copies the rest
//! ([`super::damage::SkipDamage`]). Top-level metadata records are copied too. What could not be
//! saved is reported ([`RecoverReport::lost`]). The crate has no recover function
//! (crate-notes), hence this.

use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use mcap::WriteOptions;
use serde::Serialize;

use super::damage::{open_messages_skipping, scan_damage, ReadDamage};
use super::error::RecordError;
use super::framing::scan_records;
use super::live_file::TrailerKind;

/// What was saved.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecoverReport {
    pub input: PathBuf,
    pub output: PathBuf,
    pub messages_saved: u64,
    pub metadata_records: u64,
    pub input_len: u64,
    /// Byte offset of the input where the readable part ended.
    pub input_valid_end: u64,
    pub input_was_complete: bool,
    /// The input was finalised by the recorder (not only valid up to its last flush).
    pub input_was_closed: bool,
    /// What could not be saved (empty: every message of the input is in the output).
    pub lost: Vec<ReadDamage>,
    /// The read error that ended the copy, if any.
    pub read_error: Option<String>,
    /// The input's summary section (after its data end) was cut or damaged; every message is
    /// before it, and the output has a new summary.
    pub summary_regenerated: bool,
}

impl RecoverReport {
    /// Something of the input is not in the output.
    pub fn lost_anything(&self) -> bool {
        !self.lost.is_empty() || self.read_error.is_some()
    }
}

/// Copy every readable message of `input` into a new, finalised `output`. An existing
/// `output` is an error unless `force`.
pub fn recover_file(
    input: &Path,
    output: &Path,
    force: bool,
) -> Result<RecoverReport, RecordError> {
    if let (Ok(a), Ok(b)) = (input.canonicalize(), output.canonicalize()) {
        if a == b {
            return Err(RecordError::Task(format!(
                "{}: recover output must differ from the input",
                output.display()
            )));
        }
    }
    let scan = scan_records(input)?;
    let damage = scan_damage(input)?;
    let reader = open_messages_skipping(input, &damage, scan.data_end)?;
    let out = if force {
        File::create(output)
    } else {
        OpenOptions::new().write(true).create_new(true).open(output)
    }
    .map_err(|e| {
        if e.kind() == std::io::ErrorKind::AlreadyExists {
            RecordError::Task(format!(
                "{} exists; not overwritten (give --force to replace it)",
                output.display()
            ))
        } else {
            RecordError::io(output, e)
        }
    })?;
    let m = |e| RecordError::mcap(output, e);
    let mut w = WriteOptions::new()
        .compression(Some(super::writer::ChunkCompression::default().mcap()))
        .compression_threads(0)
        .profile("")
        .library(format!("springride {} recover", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::with_capacity(256 * 1024, out))
        .map_err(m)?;
    for md in &scan.metadata {
        w.write_metadata(md).map_err(m)?;
    }
    let mut ids: HashMap<u16, u16> = HashMap::new();
    let mut saved = 0u64;
    let mut read_error = None;
    for item in reader {
        let msg = match item {
            Ok(msg) => msg,
            Err(e) => {
                read_error = Some(e.to_string());
                break;
            }
        };
        let id = match ids.get(&msg.channel.id) {
            Some(id) => *id,
            None => {
                let schema_id = match &msg.channel.schema {
                    Some(s) => w.add_schema(&s.name, &s.encoding, &s.data).map_err(m)?,
                    None => 0,
                };
                let id = w
                    .add_channel(
                        schema_id,
                        &msg.channel.topic,
                        &msg.channel.message_encoding,
                        &msg.channel.metadata,
                    )
                    .map_err(m)?;
                ids.insert(msg.channel.id, id);
                id
            }
        };
        let header = MessageHeader {
            channel_id: id,
            sequence: msg.sequence,
            log_time: msg.log_time,
            publish_time: msg.publish_time,
        };
        w.write_to_known_channel(&header, &msg.data).map_err(m)?;
        saved += 1;
    }
    w.finish().map_err(m)?;
    let mut buf = w.into_inner();
    std::io::Write::flush(&mut buf).map_err(|e| RecordError::io(output, e))?;
    buf.get_ref()
        .sync_all()
        .map_err(|e| RecordError::io(output, e))?;
    Ok(RecoverReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        messages_saved: saved,
        metadata_records: scan.metadata.len() as u64,
        input_len: scan.file_len,
        input_valid_end: scan.valid_end,
        input_was_complete: scan.complete,
        input_was_closed: scan.complete
            && scan
                .footer
                .is_some_and(|f| TrailerKind::of_footer(&f) == TrailerKind::Final),
        summary_regenerated: !scan.complete && scan.data_end.is_some(),
        lost: damage,
        read_error,
    })
}
