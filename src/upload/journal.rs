//! The upload journal: a small append-only file, one JSON line per state change of a file,
//! each `fdatasync`ed before the uploader goes on. It survives a power cut: a torn last line
//! (or any line that does not parse) is skipped at replay and counted.
//!
//! Lines (`op`): `start` (key, size, SHA-256, the multipart upload id or none for a single
//! `PUT`), `part` (index and ETag of a part S3 has), `restart` (the upload is abandoned: start
//! again from the first byte), `done` (verified in the bucket), `gone` (the local file vanished
//! before it was uploaded), `deleted` (removed locally after `done`).
//!
//! At open the journal is replayed into a [`JournalState`] and rewritten compacted (what each
//! file's state needs, written to a temporary file, synced, renamed over the old one, directory
//! synced), so it does not grow without bound.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{self, BufRead, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// One state change of one file (`file`: its local path as the uploader names it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case")]
pub enum Entry {
    Start {
        file: String,
        key: String,
        size: u64,
        sha256: String,
        upload_id: Option<String>,
    },
    Part {
        file: String,
        index: usize,
        etag: String,
    },
    Restart {
        file: String,
    },
    Done {
        file: String,
        key: String,
        size: u64,
        sha256: String,
    },
    Gone {
        file: String,
    },
    Deleted {
        file: String,
    },
}

/// A multipart upload in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct InProgress {
    pub key: String,
    pub size: u64,
    pub sha256: String,
    pub upload_id: Option<String>,
    /// ETags of parts 0, 1, … that S3 has (contiguous from 0).
    pub parts: Vec<String>,
}

/// Where a file stands after replay.
#[derive(Debug, Clone, PartialEq)]
pub enum FileState {
    /// Started (maybe with parts), not verified: queued again.
    InProgress(InProgress),
    /// Restarted after a start: queued again, from its first byte.
    Pending,
    Done {
        key: String,
        size: u64,
        sha256: String,
        deleted: bool,
    },
    Gone,
}

/// The replayed journal.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JournalState {
    pub files: BTreeMap<String, FileState>,
    /// Lines that did not parse (a torn last line after a power cut).
    pub skipped_lines: usize,
}

impl JournalState {
    /// Apply one entry.
    pub fn apply(&mut self, e: Entry) {
        match e {
            Entry::Start {
                file,
                key,
                size,
                sha256,
                upload_id,
            } => {
                self.files.insert(
                    file,
                    FileState::InProgress(InProgress {
                        key,
                        size,
                        sha256,
                        upload_id,
                        parts: Vec::new(),
                    }),
                );
            }
            Entry::Part { file, index, etag } => {
                if let Some(FileState::InProgress(p)) = self.files.get_mut(&file) {
                    if index == p.parts.len() {
                        p.parts.push(etag);
                    } else if index < p.parts.len() {
                        p.parts[index] = etag;
                    }
                }
            }
            Entry::Restart { file } => {
                self.files.insert(file, FileState::Pending);
            }
            Entry::Done {
                file,
                key,
                size,
                sha256,
            } => {
                self.files.insert(
                    file,
                    FileState::Done {
                        key,
                        size,
                        sha256,
                        deleted: false,
                    },
                );
            }
            Entry::Gone { file } => {
                self.files.insert(file, FileState::Gone);
            }
            Entry::Deleted { file } => {
                if let Some(FileState::Done { deleted, .. }) = self.files.get_mut(&file) {
                    *deleted = true;
                }
            }
        }
    }

    /// Replay journal text: every line that parses, in order.
    pub fn replay(text: &[u8]) -> JournalState {
        let mut st = JournalState::default();
        for line in text.split(|&b| b == b'\n') {
            if line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            match serde_json::from_slice::<Entry>(line) {
                Ok(e) => st.apply(e),
                Err(_) => st.skipped_lines += 1,
            }
        }
        st
    }

    /// The entries that rebuild this state.
    fn compacted(&self) -> Vec<Entry> {
        let mut out = Vec::new();
        for (file, s) in &self.files {
            let file = file.clone();
            match s {
                FileState::InProgress(p) => {
                    out.push(Entry::Start {
                        file: file.clone(),
                        key: p.key.clone(),
                        size: p.size,
                        sha256: p.sha256.clone(),
                        upload_id: p.upload_id.clone(),
                    });
                    for (index, etag) in p.parts.iter().enumerate() {
                        out.push(Entry::Part {
                            file: file.clone(),
                            index,
                            etag: etag.clone(),
                        });
                    }
                }
                FileState::Pending => out.push(Entry::Restart { file }),
                FileState::Done {
                    key,
                    size,
                    sha256,
                    deleted,
                } => {
                    out.push(Entry::Done {
                        file: file.clone(),
                        key: key.clone(),
                        size: *size,
                        sha256: sha256.clone(),
                    });
                    if *deleted {
                        out.push(Entry::Deleted { file });
                    }
                }
                FileState::Gone => out.push(Entry::Gone { file }),
            }
        }
        out
    }
}

/// The open journal (append side).
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
}

fn line(e: &Entry) -> Vec<u8> {
    let mut v = serde_json::to_vec(e).unwrap_or_default();
    v.push(b'\n');
    v
}

fn sync_dir(path: &Path) -> io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    File::open(dir)?.sync_all()
}

impl Journal {
    /// Replay the journal at `path` (none yet: empty), rewrite it compacted, open it to append.
    pub fn open(path: &Path) -> io::Result<(Journal, JournalState)> {
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d)?;
        }
        let state = match std::fs::read(path) {
            Ok(text) => JournalState::replay(&text),
            Err(e) if e.kind() == io::ErrorKind::NotFound => JournalState::default(),
            Err(e) => return Err(e),
        };
        let tmp = path.with_extension("tmp");
        {
            let mut f = File::create(&tmp)?;
            let mut buf = Vec::new();
            for e in state.compacted() {
                buf.extend(line(&e));
            }
            f.write_all(&buf)?;
            f.sync_all()?;
        }
        std::fs::rename(&tmp, path)?;
        sync_dir(path)?;
        let file = OpenOptions::new().append(true).open(path)?;
        Ok((
            Journal {
                path: path.to_path_buf(),
                file,
            },
            state,
        ))
    }

    /// Append one entry and `fdatasync` it (blocking: call on the blocking pool).
    pub fn append(&mut self, e: &Entry) -> io::Result<()> {
        self.file.write_all(&line(e))?;
        self.file.sync_data()
    }

    /// The journal's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Every line of a journal file that parses (tests and tools).
pub fn read_entries(path: &Path) -> io::Result<Vec<Entry>> {
    let f = File::open(path)?;
    let mut out = Vec::new();
    for l in io::BufReader::new(f).split(b'\n') {
        if let Ok(e) = serde_json::from_slice::<Entry>(&l?) {
            out.push(e);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replay_skips_a_torn_last_line_and_compacts() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(".upload-journal");
        let (mut j, st) = Journal::open(&p).unwrap();
        assert!(st.files.is_empty());
        let start = |f: &str| Entry::Start {
            file: f.into(),
            key: format!("k/{f}"),
            size: 20,
            sha256: "ab".into(),
            upload_id: Some("u1".into()),
        };
        j.append(&start("a")).unwrap();
        j.append(&Entry::Part {
            file: "a".into(),
            index: 0,
            etag: "e0".into(),
        })
        .unwrap();
        j.append(&start("b")).unwrap();
        j.append(&Entry::Done {
            file: "b".into(),
            key: "k/b".into(),
            size: 20,
            sha256: "ab".into(),
        })
        .unwrap();
        j.append(&Entry::Deleted { file: "b".into() }).unwrap();
        j.append(&Entry::Gone { file: "c".into() }).unwrap();
        drop(j);
        // A power cut in the middle of the next line.
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(br#"{"op":"part","file":"a","ind"#).unwrap();
        drop(f);
        let (_, st) = Journal::open(&p).unwrap();
        assert_eq!(st.skipped_lines, 1);
        match &st.files["a"] {
            FileState::InProgress(p) => assert_eq!(p.parts, ["e0"]),
            s => panic!("{s:?}"),
        }
        assert!(matches!(
            st.files["b"],
            FileState::Done { deleted: true, .. }
        ));
        assert_eq!(st.files["c"], FileState::Gone);
        // Compacted: the same state, no torn line.
        let (_, again) = Journal::open(&p).unwrap();
        assert_eq!(again.files, st.files);
        assert_eq!(again.skipped_lines, 0);
    }
}
