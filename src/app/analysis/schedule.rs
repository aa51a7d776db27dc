//! The scheduling of an analysis run: the inputs one after another (each read and decoded on
//! a thread of its own when a second core is free), or several at once on `jobs` threads,
//! merged in input order so that every output byte is the sequential run's.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Condvar, Mutex};

use anyhow::{bail, Context};

use super::sink::Sink;
use super::{input_label, Progress};
use crate::evaluate::analysis::AnalysisConfig;
use crate::evaluate::evaluator::{Evaluator, InputTail, SegmentReport};
use crate::evaluate::segment::SegmentSpec;
use crate::event::SourceEvent;
use crate::network::Model;
use crate::sources::replay::{MeasuredInput, ReplayError, Replayed};

/// Opens an input and measures its rate ([`MeasuredInput::open`]).
pub(super) type OpenInput<'a> =
    dyn Fn(&Path) -> Result<(f64, MeasuredInput), ReplayError> + Sync + 'a;

/// What every input's evaluation shares.
pub(super) struct Run<'a> {
    pub(super) inputs: &'a [PathBuf],
    pub(super) cfg: &'a AnalysisConfig,
    /// The first input's sample rate (the models').
    pub(super) fs: f64,
    /// An input opened, its rate measured ([`MeasuredInput::open`]).
    pub(super) open_of: &'a OpenInput<'a>,
    /// The first input as measured for `fs`, until its evaluation takes it.
    pub(super) first: Mutex<Option<MeasuredInput>>,
    pub(super) progress: &'a dyn Progress,
}

/// One input evaluated alone ([`Evaluator::for_one_input`]), in the order the sequential run
/// produces and checks things.
struct Outcome {
    /// The sample-rate check (before the previous input's last segment is emitted).
    rate: anyhow::Result<()>,
    /// The segments closed while reading.
    reports: Vec<SegmentReport>,
    /// The segment open at the end (emitted when the next input passes its rate check).
    last: Option<SegmentReport>,
    /// The rest, or the reading error after `reports`.
    read: anyhow::Result<(InputTail, Option<String>)>,
}

/// A worker's message to the merge of [`Run::parallel`], for input `i`.
enum Message {
    /// The next samples of the input's drive-chain tape ([`Evaluator::take_drive_tape`]): run
    /// by the merge as soon as the inputs before it are merged, while the input is still being
    /// evaluated, so that the last input's merge is not all left for after its end.
    Drive(Vec<f64>),
    /// The input is done.
    Done(Box<Outcome>),
}

/// Events between two [`Message::Drive`] hand-overs (and progress reports).
const HANDOVER_EVENTS: u64 = 65_536;

/// Events between two progress reports of [`Run::sequential`].
const PROGRESS_EVENTS: u64 = 65_536;

/// An input's messages that came before the merge reached it.
#[derive(Default)]
struct Held {
    drive: Vec<Vec<f64>>,
    done: Option<Box<Outcome>>,
}

impl Run<'_> {
    /// Input `i`, opened with its first samples read ahead (the first input as its rate was
    /// measured); the sample rate of input `i > 0` agrees with the first input's.
    fn open_input(&self, i: usize) -> anyhow::Result<MeasuredInput> {
        let path = &self.inputs[i];
        if i == 0 {
            if let Some(first) = self.first.lock().unwrap_or_else(|e| e.into_inner()).take() {
                return Ok(first);
            }
        }
        let (file_fs, input) = (self.open_of)(path)?;
        if i > 0 && (file_fs - self.fs).abs() > 1e-6 * self.fs {
            bail!(
                "{}: sample rate {file_fs} Hz differs from the first input's {} Hz; analyse them separately",
                path.display(),
                self.fs
            );
        }
        Ok(input)
    }

    /// `--jobs 1` (or one input): the inputs one after another through the run's evaluator,
    /// each segment emitted as it closes; `pipelined`: each input read and decoded on a
    /// thread of its own ([`Run::read_pipelined`]).
    pub(super) fn sequential(
        &self,
        eval: &mut Evaluator,
        sink: &mut Sink<'_>,
        pipelined: bool,
    ) -> anyhow::Result<()> {
        let mut total: u64 = 0;
        let mut failed: Option<anyhow::Error> = None;
        for (i, path) in self.inputs.iter().enumerate() {
            let mut input = self.open_input(i)?;
            if let Some(seg) = eval.begin_input(&input_label(path)) {
                sink.emit(seg)?;
            }
            self.progress.input(path);
            let mut emit = |seg: SegmentReport| {
                if failed.is_none() {
                    if let Err(e) = sink.emit(seg) {
                        failed = Some(e);
                    }
                }
            };
            // Every 65,536 events, as one event at a time would report them.
            let mut count = |n: u64| {
                let before = total;
                total += n;
                if total / PROGRESS_EVENTS > before / PROGRESS_EVENTS {
                    self.progress
                        .events(path, total / PROGRESS_EVENTS * PROGRESS_EVENTS);
                }
            };
            let bad = if pipelined {
                self.read_pipelined(input, |ev| {
                    if let Some(seg) = eval.push_event(ev) {
                        emit(seg);
                    }
                    count(1);
                })?
            } else {
                input.drain_runs(|item| match item {
                    Replayed::Event(ev) => {
                        if let Some(seg) = eval.push_event(ev) {
                            emit(seg);
                        }
                        count(1);
                    }
                    Replayed::Samples(run) => {
                        eval.push_samples(run, &mut emit);
                        count(run.len() as u64);
                    }
                })?
            };
            if let Some(e) = failed.take() {
                return Err(e);
            }
            if let Some(msg) = bad.summary(path) {
                self.progress.warn(&msg);
            }
            self.progress.input_done();
        }
        Ok(())
    }

    /// The events of `input`, in order, to `f` — as `input.drain(f)` — read and decoded on a
    /// second thread, handed over in batches.
    fn read_pipelined(
        &self,
        mut input: MeasuredInput,
        mut f: impl FnMut(&SourceEvent),
    ) -> Result<crate::sources::replay::BadRows, ReplayError> {
        const BATCH: usize = 4096;
        std::thread::scope(|scope| {
            let (full_tx, full_rx) = mpsc::sync_channel::<Vec<SourceEvent>>(4);
            let (empty_tx, empty_rx) = mpsc::channel::<Vec<SourceEvent>>();
            let reader = scope.spawn(move || {
                let mut batch = Vec::with_capacity(BATCH);
                let bad = input.drain(|ev| {
                    batch.push(ev.clone());
                    if batch.len() == BATCH {
                        let next = empty_rx
                            .try_recv()
                            .unwrap_or_else(|_| Vec::with_capacity(BATCH));
                        // The receiver lives until this thread ends.
                        let _ = full_tx.send(std::mem::replace(&mut batch, next));
                    }
                });
                if !batch.is_empty() {
                    let _ = full_tx.send(batch);
                }
                bad
            });
            for mut batch in full_rx {
                batch.iter().for_each(&mut f);
                batch.clear();
                let _ = empty_tx.send(batch);
            }
            reader
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        })
    }

    /// Input `i` alone (a worker of [`Run::parallel`]); `stop` cuts the work short.
    #[allow(clippy::too_many_arguments)]
    fn evaluate_one(
        &self,
        i: usize,
        specs: &Option<Vec<SegmentSpec>>,
        model: &Option<Model>,
        keep_plots: bool,
        events: &AtomicU64,
        stop: &AtomicBool,
        tapes: &Mutex<Vec<Vec<f64>>>,
        tx: &mpsc::Sender<(usize, Message)>,
    ) -> Outcome {
        let path = &self.inputs[i];
        let mut reports = Vec::new();
        let mut last = None;
        let mut input = match self.open_input(i) {
            Ok(input) => input,
            Err(e) => {
                return Outcome {
                    rate: Err(e),
                    reports,
                    last,
                    read: Ok(Default::default()),
                }
            }
        };
        let mut read = || -> anyhow::Result<(InputTail, Option<String>)> {
            let mut eval =
                Evaluator::for_one_input(self.cfg, self.fs, specs.clone(), model.clone())?;
            let spare = || tapes.lock().unwrap_or_else(|e| e.into_inner()).pop();
            if let Some(tape) = spare() {
                eval.reuse_drive_tape(tape);
            }
            eval.begin_input(&input_label(path));
            let keep = |mut seg: SegmentReport| {
                if !keep_plots {
                    seg.plots = Default::default();
                }
                seg
            };
            let mut n: u64 = 0;
            let bad = input.drain_runs(|item| {
                let before = n;
                n += match item {
                    Replayed::Event(_) => 1,
                    Replayed::Samples(run) => run.len() as u64,
                };
                // A hand-over before the events that cross a multiple of HANDOVER_EVENTS (the
                // drive chain takes its samples in order whatever the pieces).
                if n / HANDOVER_EVENTS > before / HANDOVER_EVENTS {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let total =
                        events.fetch_add(HANDOVER_EVENTS, Ordering::Relaxed) + HANDOVER_EVENTS;
                    self.progress.events(path, total);
                    let piece = eval.take_drive_tape(spare().unwrap_or_default());
                    if !piece.is_empty() {
                        // A closed receiver: the merge stopped (it ends the run).
                        let _ = tx.send((i, Message::Drive(piece)));
                    }
                }
                match item {
                    Replayed::Event(ev) => {
                        if let Some(seg) = eval.push_event(ev) {
                            reports.push(keep(seg));
                        }
                    }
                    Replayed::Samples(run) => eval.push_samples(run, |seg| reports.push(keep(seg))),
                }
            })?;
            let (closed, tail) = eval.finish_input();
            last = closed.map(keep);
            Ok((tail, bad.summary(path)))
        };
        let read = read();
        Outcome {
            rate: Ok(()),
            reports,
            last,
            read,
        }
    }

    /// `--jobs N`: the inputs evaluated alone on `jobs` threads, merged in input order into
    /// the run's evaluator ([`Evaluator::absorb_input`]: segment numbers, labels, pending input
    /// damage and the whole-drive chain, the state that crosses inputs), so every output byte
    /// is that of [`Run::sequential`]. An input's segments are emitted when it and all before
    /// it are done. At most `2 × jobs` inputs are in flight or waiting to be merged, each
    /// holding its drive-chain samples (8 bytes a sample): with `jobs + 1`, inputs of equal
    /// length finishing together left a worker idle while the first was merged.
    pub(super) fn parallel(
        &self,
        jobs: usize,
        specs: &Option<Vec<SegmentSpec>>,
        model: &Option<Model>,
        keep_plots: bool,
        eval: &mut Evaluator,
        sink: &mut Sink<'_>,
    ) -> anyhow::Result<()> {
        let n = self.inputs.len();
        let window = 2 * jobs;
        // (next input to start, inputs merged)
        let gate = (Mutex::new((0usize, 0usize)), Condvar::new());
        let stop = AtomicBool::new(false);
        let events = AtomicU64::new(0);
        // Drive-chain buffers of merged inputs, for the next ones.
        let tapes = Mutex::new(Vec::new());
        let (tx, rx) = mpsc::channel::<(usize, Message)>();
        std::thread::scope(|scope| {
            for _ in 0..jobs.min(n) {
                let tx = tx.clone();
                let (gate, stop, events, tapes) = (&gate, &stop, &events, &tapes);
                scope.spawn(move || loop {
                    let i = {
                        let mut g = gate.0.lock().unwrap_or_else(|e| e.into_inner());
                        while !stop.load(Ordering::Relaxed) && g.0 < n && g.0 >= g.1 + window {
                            g = gate.1.wait(g).unwrap_or_else(|e| e.into_inner());
                        }
                        if stop.load(Ordering::Relaxed) || g.0 >= n {
                            return;
                        }
                        g.0 += 1;
                        g.0 - 1
                    };
                    let out =
                        self.evaluate_one(i, specs, model, keep_plots, events, stop, tapes, &tx);
                    if tx.send((i, Message::Done(Box::new(out)))).is_err() {
                        return;
                    }
                });
            }
            drop(tx);
            let merged = self.merge(n, &rx, &gate, &tapes, eval, sink);
            {
                // Under the lock, so that no worker misses the wake-up between its check and
                // its wait.
                let _g = gate.0.lock().unwrap_or_else(|e| e.into_inner());
                stop.store(true, Ordering::Relaxed);
            }
            gate.1.notify_all();
            merged
        })
    }

    /// The workers' outcomes in input order into `eval` and `sink`; the drive-chain samples
    /// of the next input to merge as they come ([`Message::Drive`]), those of later inputs
    /// when it is their turn.
    fn merge(
        &self,
        n: usize,
        rx: &mpsc::Receiver<(usize, Message)>,
        gate: &(Mutex<(usize, usize)>, Condvar),
        tapes: &Mutex<Vec<Vec<f64>>>,
        eval: &mut Evaluator,
        sink: &mut Sink<'_>,
    ) -> anyhow::Result<()> {
        let mut waiting = std::collections::BTreeMap::<usize, Held>::new();
        let mut held_last: Option<SegmentReport> = None;
        let mut next = 0;
        let absorb_drive = |eval: &mut Evaluator, piece: Vec<f64>| {
            eval.absorb_drive(&piece);
            tapes.lock().unwrap_or_else(|e| e.into_inner()).push(piece);
        };
        while next < n {
            let held = waiting.entry(next).or_default();
            for piece in held.drive.drain(..) {
                absorb_drive(eval, piece);
            }
            let Some(out) = held.done.take() else {
                let (i, msg) = rx.recv().context("an analysis thread stopped")?;
                match msg {
                    Message::Drive(piece) if i == next => absorb_drive(eval, piece),
                    Message::Drive(piece) => waiting.entry(i).or_default().drive.push(piece),
                    Message::Done(out) => waiting.entry(i).or_default().done = Some(out),
                }
                continue;
            };
            waiting.remove(&next);
            let Outcome {
                rate,
                mut reports,
                last,
                read,
            } = *out;
            rate?;
            if let Some(seg) = held_last.take() {
                sink.emit(seg)?;
            }
            let (tail, msg, failed) = match read {
                Ok((tail, msg)) => (Some(tail), msg, None),
                Err(e) => (None, None, Some(e)),
            };
            let closed = reports.len();
            reports.extend(last);
            if let Some(tape) = eval.absorb_input(&mut reports, tail) {
                tapes.lock().unwrap_or_else(|e| e.into_inner()).push(tape);
            }
            let mut reports = reports.into_iter();
            for seg in reports.by_ref().take(closed) {
                sink.emit(seg)?;
            }
            if let Some(e) = failed {
                return Err(e);
            }
            held_last = reports.next();
            if let Some(msg) = msg {
                self.progress.warn(&msg);
            }
            self.progress.input_done();
            next += 1;
            let mut g = gate.0.lock().unwrap_or_else(|e| e.into_inner());
            g.1 = next;
            gate.1.notify_all();
        }
        if let Some(seg) = held_last {
            sink.emit(seg)?;
        }
        Ok(())
    }
}
