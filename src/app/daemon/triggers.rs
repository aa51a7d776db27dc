//! The daemon's triggers: each firing of a `[[trigger]]` ([`TriggerSet`]) becomes a snapshot
//! file (requested from the recorder at the start, its end given at the end: written on the
//! recorder's thread), an annotation on `/events` at its end (recorded and live), and with
//! `alarm = true` a warning in the log, a live alarm ([`LiveServer::alarm`]: `/log` WARNING,
//! `/diagnostics`, `/events`, a WebSocket status until it clears) and an entry in the active
//! alarms (`ctl status`) until it ends. [`Triggers::snapshot`] is a requested snapshot (`ctl snapshot`).

use std::path::{Path, PathBuf};

use super::RecordPort;
use crate::config::Config;
use crate::evaluate::trigger::{TriggerFiring, TriggerSet};
use crate::event::SourceEvent;
use crate::live::LiveServer;
use crate::recording::{snapshot_file_name, Annotation, SnapshotRequest};

/// An alarm in force: a firing of a trigger with `alarm = true`, until the firing ends.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ActiveAlarm {
    /// The trigger's name.
    pub trigger: String,
    /// Its signal (`abs_accel_mps2`, …).
    pub signal: &'static str,
    /// The firing's start, data time (ns since the Unix epoch).
    pub since_ns: i64,
    /// The value that fired it (the firing's peak is in its `/events` message).
    pub value: f64,
}

/// A firing in progress.
struct Active {
    index: usize,
    snapshot_id: u64,
    path: PathBuf,
}

/// The triggers of a running daemon.
pub struct Triggers {
    set: TriggerSet,
    scratch: Vec<TriggerFiring>,
    active: Vec<Active>,
    alarms: Vec<ActiveAlarm>,
    vehicle: String,
    snapshot_dir: PathBuf,
    /// The ring's span (the most a requested snapshot can reach back), s.
    buffer_s: f64,
    /// `recorder.min_free_bytes`: no requested snapshot below it.
    min_free_bytes: u64,
    next_id: u64,
    /// Firings so far.
    pub fired: u64,
}

impl Triggers {
    /// The triggers of `cfg` at the accelerometer's rate (none if they cannot be built: logged;
    /// `Daemon::build` checks them first, so that does not happen).
    pub fn new(cfg: &Config, sample_rate_hz: f64) -> Self {
        let set =
            TriggerSet::new(&cfg.triggers, &cfg.analysis, sample_rate_hz).unwrap_or_else(|e| {
                tracing::error!("{e}: no triggers");
                TriggerSet::new(&[], &cfg.analysis, sample_rate_hz).expect("no triggers build")
            });
        Triggers {
            set,
            scratch: Vec::new(),
            active: Vec::new(),
            alarms: Vec::new(),
            vehicle: cfg.recorder.vehicle.clone(),
            snapshot_dir: cfg.recorder.snapshot_dir(),
            buffer_s: cfg.recorder.snapshot_buffer_s,
            min_free_bytes: cfg.recorder.min_free_bytes,
            next_id: 0,
            fired: 0,
        }
    }

    /// One event, before the recorder gets it (so a snapshot starting at this sample holds
    /// it and one ending before it does not). A single branch without triggers.
    #[inline]
    pub fn handle<R: RecordPort>(
        &mut self,
        ev: &SourceEvent,
        rec: &mut R,
        live: Option<&mut LiveServer>,
        now_ns: u64,
    ) {
        if self.set.is_empty() {
            return;
        }
        self.set.push_event(ev, &mut self.scratch);
        if !self.scratch.is_empty() {
            self.apply(rec, live, now_ns);
        }
    }

    /// The end of the input: every firing in progress ends.
    pub fn finish<R: RecordPort>(&mut self, rec: &mut R, now_ns: u64) {
        self.set.finish(&mut self.scratch);
        self.apply(rec, None, now_ns);
    }

    /// The alarms in force.
    pub fn active_alarms(&self) -> Vec<ActiveAlarm> {
        self.alarms.clone()
    }

    fn apply<R: RecordPort>(
        &mut self,
        rec: &mut R,
        mut live: Option<&mut LiveServer>,
        now_ns: u64,
    ) {
        for f in std::mem::take(&mut self.scratch) {
            match f {
                TriggerFiring::Start {
                    index,
                    time_ns,
                    value,
                    window_start_ns,
                } => {
                    self.fired += 1;
                    let cfg = self.set.config(index).clone();
                    let signal = self.set.signal(index).name();
                    let start = window_start_ns.max(0) as u64;
                    let (id, path) =
                        self.request_snapshot(rec, start, None, &cfg.name, cfg.name.clone());
                    tracing::info!(trigger = %cfg.name, signal, value, snapshot = %path.display(), "trigger fired");
                    if cfg.alarm {
                        tracing::warn!(trigger = %cfg.name, signal, value, "ALARM: trigger {} fired ({signal} = {value})", cfg.name);
                        if let Some(l) = live.as_deref_mut() {
                            l.alarm(
                                &cfg.name,
                                format!("ALARM {}: {signal} = {value}", cfg.name),
                                now_ns,
                                true,
                            );
                        }
                        self.alarms.push(ActiveAlarm {
                            trigger: cfg.name.clone(),
                            signal,
                            since_ns: time_ns,
                            value,
                        });
                    }
                    self.active.push(Active {
                        index,
                        snapshot_id: id,
                        path,
                    });
                }
                TriggerFiring::End {
                    index,
                    start_ns,
                    end_ns,
                    peak,
                    window_start_ns,
                    window_end_ns,
                } => {
                    let Some(pos) = self.active.iter().position(|a| a.index == index) else {
                        continue;
                    };
                    let a = self.active.remove(pos);
                    let cfg = self.set.config(index);
                    let signal = self.set.signal(index).name();
                    rec.snapshot_end(a.snapshot_id, window_end_ns.max(0) as u64);
                    let file = file_name_of(&a.path);
                    let annotation = Annotation {
                        start_ns: start_ns.max(0) as u64,
                        end_ns: end_ns.max(0) as u64,
                        kind: "trigger".into(),
                        metadata: vec![
                            ("trigger".into(), cfg.name.clone()),
                            ("signal".into(), signal.into()),
                            ("peak".into(), format!("{peak:?}")),
                            ("snapshot".into(), file),
                            ("window_start_ns".into(), window_start_ns.to_string()),
                            ("window_end_ns".into(), window_end_ns.to_string()),
                        ],
                    };
                    if let Some(l) = live.as_deref_mut() {
                        l.annotation(&annotation, now_ns);
                    }
                    rec.annotate(annotation);
                    tracing::info!(trigger = %cfg.name, signal, peak, duration_s = (end_ns - start_ns) as f64 * 1e-9, "trigger firing ended");
                    if let Some(i) = self.alarms.iter().position(|al| al.trigger == cfg.name) {
                        self.alarms.remove(i);
                        if let Some(l) = live.as_deref_mut() {
                            l.alarm(
                                &cfg.name,
                                format!("alarm {} cleared (peak {signal} = {peak})", cfg.name),
                                now_ns,
                                false,
                            );
                        }
                    }
                }
            }
        }
    }

    /// A requested snapshot: `[now − before_s, now + after_s]` of data time (`now`: the latest
    /// sample's), written beside the recording (or, in snapshot mode, the only file). Returns
    /// the file's path (the recorder adds `-2`, … if that name is taken).
    pub fn snapshot<R: RecordPort>(
        &mut self,
        rec: &mut R,
        now_ns: u64,
        before_s: f64,
        after_s: f64,
    ) -> Result<PathBuf, String> {
        if !(before_s.is_finite() && before_s >= 0.0) {
            return Err(format!("before {before_s} s must be ≥ 0"));
        }
        if !(after_s.is_finite() && (0.0..=3600.0).contains(&after_s)) {
            return Err(format!("after {after_s} s must be in [0, 3600]"));
        }
        if before_s > self.buffer_s {
            return Err(format!(
                "before {before_s} s reaches back further than the snapshot ring holds \
                 (recorder.snapshot_buffer_s = {} s)",
                self.buffer_s
            ));
        }
        // The recorder refuses it below its floor too (a firing's is refused there, logged).
        if let Some(free) = rec.status().free_disk_bytes {
            if free < self.min_free_bytes {
                return Err(format!(
                    "no snapshot written: free disk space {free} B is below \
                     recorder.min_free_bytes = {} B",
                    self.min_free_bytes
                ));
            }
        }
        let start = now_ns.saturating_sub((before_s * 1e9).round() as u64);
        let end = now_ns.saturating_add((after_s * 1e9).round() as u64);
        let (_, path) = self.request_snapshot(rec, start, Some(end), "snapshot", "request".into());
        tracing::info!(snapshot = %path.display(), before_s, after_s, "snapshot requested");
        Ok(path)
    }

    /// Ask the recorder for a snapshot file from `start_ns` (to `end_ns`, or until
    /// [`RecordPort::snapshot_end`]), named `<vehicle>_<UTC of start>_<name>.mcap`, its
    /// `snapshot_trigger` metadata `trigger`: the new snapshot's id and path.
    fn request_snapshot<R: RecordPort>(
        &mut self,
        rec: &mut R,
        start_ns: u64,
        end_ns: Option<u64>,
        name: &str,
        trigger: String,
    ) -> (u64, PathBuf) {
        let path = self
            .snapshot_dir
            .join(snapshot_file_name(&self.vehicle, start_ns, name));
        let id = self.next_id;
        self.next_id += 1;
        rec.snapshot(SnapshotRequest {
            id,
            path: path.clone(),
            start_ns,
            end_ns,
            metadata: vec![("snapshot_trigger".into(), trigger)],
        });
        (id, path)
    }
}

fn file_name_of(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}
