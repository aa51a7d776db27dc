//! Per-segment streaming evaluation over a sweep of spring stiffnesses (the paper's Table 2,
//! produced sample by sample as the car drives).
//!
//! For every stiffness variant the measured lower-arm acceleration drives a quarter car; its
//! sprung-mass acceleration feeds the ISO 2631-1 measures (time-domain a_w, VDV, MTVV, and the
//! one-third-octave band method of the paper's Eq. 1) and its spring force the rainflow /
//! strain-life fatigue chain — all variants at once in [`Sweep`], which gives the scalar models'
//! results ([`crate::quarter_car::QuarterCar`], [`crate::iso2631::RideEvaluator`],
//! [`crate::iso2631::BandEvaluator`], [`crate::fatigue::SpringFatigue`]) bit for bit. The input
//! itself feeds [`SignalStats`] and [`Welch`]. Memory is bounded: nothing stores the signal.
//! Non-finite input samples are skipped and flag the segment (`non_finite_samples`).
//!
//! **Segments are independent blocks.** At each segment start the per-segment models start from
//! rest (quarter car at static equilibrium, empty rainflow residue), exactly as if the segment
//! were evaluated alone — the way the paper replays each road record through its model. Blocks
//! to failure of a segment is `1 / damage` of that block, its residue closed by
//! [`ResidueMode`]. **The whole drive** runs a second, continuous quarter car + fatigue chain per
//! variant ([`Sweep::drive`]) that never resets, so its damage is that of the unsplit signal,
//! the rainflow residue carried across segment boundaries.
//!
//! Per road label (e.g. all `residential` segments), a_w is combined by energy over time,
//! `a_w = sqrt(Σ a_w,i² T_i / Σ T_i)`, and the label's block is all its segments: damage adds
//! (Miner), blocks to failure = 1 / Σ damage.

use serde::Serialize;

use super::analysis::AnalysisConfig;
use crate::envelope::{Bin, Envelope};
use crate::evaluate::segment::{Decision, SegmentSpec, Segmenter};
use crate::event::Sample;
use crate::event::{DiagnosticKind, SourceEvent};
use crate::fatigue::RangeHistogram;
use crate::iso2631::Comfort;
use crate::network::Model;
use crate::rainflow::ResidueMode;
use crate::stats::SignalStats;
use crate::sweep::{Sweep, SweepError};
use crate::welch::Welch;

/// Errors building the evaluator (bad parameters; names the variant).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("stiffness variant {stiffness_n_per_mm} N/mm: {message}")]
    Variant {
        stiffness_n_per_mm: f64,
        message: String,
    },
    #[error("{0}")]
    Setup(String),
}

/// Input-signal statistics of a segment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InputStats {
    pub mean_mps2: f64,
    pub rms_mps2: f64,
    pub kurtosis: f64,
    pub crest_factor: f64,
    pub psd_peak_hz: Option<f64>,
}

/// Results of one stiffness variant over one segment (field names are part of the interface).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariantReport {
    pub stiffness_n_per_mm: f64,
    pub natural_frequency_hz: f64,
    pub damping_ratio: f64,
    pub aw_mps2: f64,
    pub aw_band_mps2: f64,
    pub vdv_mps175: f64,
    pub mtvv_mps2: f64,
    pub crest_factor: f64,
    pub comfort: Comfort,
    pub spring_force_min_n: f64,
    pub spring_force_max_n: f64,
    pub cycles: f64,
    pub damage: f64,
    pub blocks_to_failure: f64,
    /// Rainflow histogram of the nominal stress ranges (fixed bins, MPa).
    pub stress_range_histogram: RangeHistogram,
    /// a_w predicted by the configured network from (f_n, blocks_to_failure).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predicted_aw_mps2: Option<f64>,
    /// predicted − measured a_w.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predicted_minus_measured_mps2: Option<f64>,
}

/// One road segment's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentReport {
    pub segment: u64,
    pub label: String,
    pub start_s: f64,
    pub end_s: f64,
    pub samples: u64,
    /// Gap events inside the segment (missing sequence numbers, reconnects).
    pub gaps: u64,
    /// Samples missing inside the segment, from the gap events.
    pub missing_samples: u64,
    /// Quality flags: `gaps`, `too_short`, `crc_errors`, `queue_drops`, `non_finite_samples`.
    pub quality: Vec<String>,
    /// `false` when the segment was shorter than `min_segment_s`: then `variants` is empty.
    pub evaluated: bool,
    pub input: InputStats,
    pub variants: Vec<VariantReport>,
    /// Bounded plot data for the HTML report (not part of the JSON interface).
    #[serde(skip)]
    pub plots: SegmentPlots,
}

/// Plot data of a segment: a min/max envelope of the input and its Welch PSD.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SegmentPlots {
    pub envelope: Vec<Bin>,
    /// (frequency Hz, PSD (m/s²)²/Hz), up to 100 Hz.
    pub psd: Vec<(f64, f64)>,
}

/// Whole-drive damage per variant (continuous chain, residue carried across segments).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriveVariant {
    pub stiffness_n_per_mm: f64,
    pub natural_frequency_hz: f64,
    pub cycles: f64,
    pub damage: f64,
    pub blocks_to_failure: f64,
}

/// Per road label and variant: the paper's Table 2 row entries.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelVariant {
    pub stiffness_n_per_mm: f64,
    pub natural_frequency_hz: f64,
    pub aw_mps2: f64,
    pub damage: f64,
    pub blocks_to_failure: f64,
}

/// One road label's aggregate over its evaluated segments.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelSummary {
    pub label: String,
    pub segments: u64,
    pub duration_s: f64,
    pub variants: Vec<LabelVariant>,
}

/// The design answer: which springs meet the life target on every label, and the softest ride.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignAnswer {
    pub life_target_blocks: f64,
    /// Stiffnesses meeting the target on every road label.
    pub meeting_target_n_per_mm: Vec<f64>,
    /// Among them, the one with the lowest a_w (mean over labels); `None` if none meets it.
    pub best_n_per_mm: Option<f64>,
    pub best_aw_mps2: Option<f64>,
}

/// Whole-drive summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriveSummary {
    pub samples: u64,
    pub segments: u64,
    pub drive: Vec<DriveVariant>,
    pub labels: Vec<LabelSummary>,
    pub design: Option<DesignAnswer>,
}

/// Accumulators of one label for Table 2.
#[derive(Debug, Clone)]
struct LabelAcc {
    label: String,
    segments: u64,
    duration_s: f64,
    aw2_t: Vec<f64>,
    damage: Vec<f64>,
}

/// The open segment.
#[derive(Debug, Clone)]
struct OpenSegment {
    label: String,
    start_s: f64,
    last_s: f64,
    samples: u64,
    gaps: u64,
    missing: u64,
    crc_errors: u64,
    drops: u64,
    /// Non-finite input samples skipped.
    non_finite: u64,
    stats: SignalStats,
    welch: Welch,
    envelope: Envelope,
}

/// The streaming evaluator: feed it [`SourceEvent`]s, get a [`SegmentReport`] the moment a
/// segment ends. Synchronous and deterministic: `run` (live) and `analyze` (replay) share it.
#[derive(Debug)]
pub struct Evaluator {
    cfg: AnalysisConfig,
    sample_rate_hz: f64,
    /// Every variant's segment and whole-drive chains.
    sweep: Sweep,
    /// A fresh Welch estimator (window and FFT plan made once), cloned for each segment.
    welch: Welch,
    segmenter: Segmenter,
    open: Option<OpenSegment>,
    t0_s: Option<f64>,
    next_index: u64,
    samples: u64,
    labels: Vec<LabelAcc>,
    model: Option<Model>,
}

impl Evaluator {
    /// Build the sweep. `specs` come from a segments file (they override `cfg.segment`).
    pub fn new(
        cfg: &AnalysisConfig,
        sample_rate_hz: f64,
        specs: Option<Vec<SegmentSpec>>,
        model: Option<Model>,
    ) -> Result<Self, PipelineError> {
        let cars: Vec<_> = cfg
            .stiffness_n_per_mm
            .iter()
            .map(|&k| cfg.quarter_car(k))
            .collect();
        let overdamped: Vec<String> = cars
            .iter()
            .filter(|c| c.damping_ratio() > 1.0)
            .map(|c| {
                format!(
                    "{} N/mm (zeta {:.2})",
                    c.stiffness_n_per_mm,
                    c.damping_ratio()
                )
            })
            .collect();
        if !overdamped.is_empty() {
            tracing::warn!(
                damping_ns_per_m = cfg.damping_ns_per_m,
                "quarter car is overdamped (zeta > 1) for {}; the paper's 15,564 N·s/m is \
                 probably a decimal slip for 1,556.4 N·s/m (zeta ~ 0.29)",
                overdamped.join(", ")
            );
        }
        let sweep = Sweep::new(&cars, &cfg.fatigue(), cfg.weighting, sample_rate_hz).map_err(
            |e| match e {
                SweepError::QuarterCar {
                    stiffness_n_per_mm,
                    source,
                } => PipelineError::Variant {
                    stiffness_n_per_mm,
                    message: source.to_string(),
                },
                e => PipelineError::Setup(e.to_string()),
            },
        )?;
        let welch = Welch::new(sample_rate_hz, cfg.welch_segment_len)
            .map_err(|e| PipelineError::Setup(format!("analysis.welch_segment_len: {e}")))?;
        Ok(Evaluator {
            cfg: cfg.clone(),
            sample_rate_hz,
            sweep,
            welch,
            segmenter: Segmenter::new(cfg.segment, cfg.segment_s, specs),
            open: None,
            t0_s: None,
            next_index: 0,
            samples: 0,
            labels: Vec::new(),
            model,
        })
    }

    /// The sample rate the models were discretised at.
    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    /// A new input (file or live run) begins; its segments are labelled `label` unless markers
    /// or a segments file say otherwise. Closes the open segment.
    pub fn begin_input(&mut self, label: &str) -> Option<SegmentReport> {
        let closed = self.close_segment();
        self.segmenter.begin_input(label);
        self.t0_s = None;
        closed
    }

    /// Feed one event; returns the report of a segment that this event closed.
    pub fn push_event(&mut self, ev: &SourceEvent) -> Option<SegmentReport> {
        match ev {
            SourceEvent::Sample(s) => self.push_sample(s),
            SourceEvent::Marker(m) => {
                self.segmenter.marker(&m.label);
                None
            }
            SourceEvent::Diagnostic(d) => {
                if let Some(open) = self.open.as_mut() {
                    match &d.kind {
                        DiagnosticKind::Gap { missing, .. } => {
                            open.gaps += 1;
                            open.missing += missing;
                        }
                        DiagnosticKind::Reconnected { .. } => open.gaps += 1,
                        DiagnosticKind::CrcError => open.crc_errors += 1,
                        DiagnosticKind::QueueDrop { count } => open.drops += count,
                        _ => {}
                    }
                }
                None
            }
        }
    }

    /// Feed one sample (the hot path).
    pub fn push_sample(&mut self, s: &Sample) -> Option<SegmentReport> {
        let t = s.time_s();
        let t0 = *self.t0_s.get_or_insert(t);
        let mut closed = None;
        match self.segmenter.decide(t - t0) {
            Decision::Continue => {}
            Decision::Start { label } => {
                closed = self.close_segment();
                self.open = Some(self.new_segment(label, t - t0));
                self.sweep.start_segment();
            }
            Decision::Outside => closed = self.close_segment(),
        }
        self.samples += 1;
        let a = s.az_mps2;
        if let Some(open) = self.open.as_mut() {
            open.samples += 1;
            open.last_s = t - t0;
            if !a.is_finite() {
                // A model fed NaN stays NaN: skip the sample, flag the segment.
                open.non_finite += 1;
                return closed;
            }
            open.stats.push(a);
            open.welch.push(a);
            open.envelope.push(t - t0, a);
            self.sweep.push(a, true);
        } else if a.is_finite() {
            self.sweep.push(a, false);
        }
        closed
    }

    fn new_segment(&self, label: String, start_s: f64) -> OpenSegment {
        OpenSegment {
            label,
            start_s,
            last_s: start_s,
            samples: 0,
            gaps: 0,
            missing: 0,
            crc_errors: 0,
            drops: 0,
            non_finite: 0,
            stats: SignalStats::new(),
            welch: self.welch.clone(),
            envelope: Envelope::new(1000),
        }
    }

    /// Close the open segment now (e.g. end of input) and report it.
    pub fn close_segment(&mut self) -> Option<SegmentReport> {
        let open = self.open.take()?;
        let index = self.next_index;
        self.next_index += 1;
        let dt = 1.0 / self.sample_rate_hz;
        let duration_s = open.samples as f64 * dt;
        let end_s = open.last_s + dt;
        let mut quality = Vec::new();
        if open.gaps > 0 {
            quality.push("gaps".to_string());
        }
        if open.crc_errors > 0 {
            quality.push("crc_errors".to_string());
        }
        if open.drops > 0 {
            quality.push("queue_drops".to_string());
        }
        if open.non_finite > 0 {
            quality.push("non_finite_samples".to_string());
        }
        let evaluated = duration_s >= self.cfg.min_segment_s;
        if !evaluated {
            quality.push("too_short".to_string());
        }
        let input = InputStats {
            // NaN (JSON null) when the segment has too few samples for the statistic.
            mean_mps2: open.stats.mean().unwrap_or(f64::NAN),
            rms_mps2: open.stats.rms().unwrap_or(f64::NAN),
            kurtosis: open.stats.kurtosis().unwrap_or(f64::NAN),
            crest_factor: open.stats.crest_factor().unwrap_or(f64::NAN),
            psd_peak_hz: open.welch.peak_frequency_hz(0.2),
        };
        let mut variants = Vec::new();
        if evaluated {
            let results = self.sweep.segment(self.cfg.residue);
            for (params, r) in self.sweep.params().iter().zip(results) {
                let natural_frequency_hz = params.natural_frequency_hz();
                let fat = r.fatigue;
                let predicted = self
                    .model
                    .as_ref()
                    .map(|m| m.predict_aw(natural_frequency_hz, fat.blocks_to_failure));
                variants.push(VariantReport {
                    stiffness_n_per_mm: params.stiffness_n_per_mm,
                    natural_frequency_hz,
                    damping_ratio: params.damping_ratio(),
                    aw_mps2: r.ride.aw_mps2,
                    aw_band_mps2: r.aw_band_mps2,
                    vdv_mps175: r.ride.vdv_mps175,
                    mtvv_mps2: r.ride.mtvv_mps2,
                    crest_factor: r.ride.crest_factor,
                    comfort: r.ride.comfort,
                    spring_force_min_n: r.spring_force_min_n,
                    spring_force_max_n: r.spring_force_max_n,
                    cycles: fat.cycles,
                    damage: fat.damage,
                    blocks_to_failure: fat.blocks_to_failure,
                    stress_range_histogram: fat.range_histogram,
                    predicted_aw_mps2: predicted,
                    predicted_minus_measured_mps2: predicted.map(|p| p - r.ride.aw_mps2),
                });
            }
            self.add_to_label(&open.label, duration_s, &variants);
        }
        let psd = open.welch.psd();
        let plots = SegmentPlots {
            envelope: open.envelope.bins().to_vec(),
            psd: psd
                .freq_hz
                .iter()
                .zip(&psd.density)
                .filter(|(f, _)| **f <= 100.0)
                .map(|(f, p)| (*f, *p))
                .collect(),
        };
        Some(SegmentReport {
            segment: index,
            label: open.label,
            start_s: open.start_s,
            end_s,
            samples: open.samples,
            gaps: open.gaps,
            missing_samples: open.missing,
            quality,
            evaluated,
            input,
            variants,
            plots,
        })
    }

    fn add_to_label(&mut self, label: &str, duration_s: f64, variants: &[VariantReport]) {
        let n = variants.len();
        let acc = match self.labels.iter().position(|l| l.label == label) {
            Some(i) => &mut self.labels[i],
            None => {
                self.labels.push(LabelAcc {
                    label: label.to_string(),
                    segments: 0,
                    duration_s: 0.0,
                    aw2_t: vec![0.0; n],
                    damage: vec![0.0; n],
                });
                self.labels.last_mut().expect("just pushed")
            }
        };
        acc.segments += 1;
        acc.duration_s += duration_s;
        for (i, v) in variants.iter().enumerate() {
            acc.aw2_t[i] += v.aw_mps2 * v.aw_mps2 * duration_s;
            acc.damage[i] += v.damage;
        }
    }

    /// End of the drive: close the open segment and summarise (drive damage with the residue
    /// closed by the configured [`ResidueMode`]).
    pub fn finish(mut self) -> (Option<SegmentReport>, DriveSummary) {
        let last = self.close_segment();
        let summary = self.summary_with(self.cfg.residue);
        (last, summary)
    }

    /// The drive summary so far (the continuous chains are cloned, not consumed).
    pub fn summary_with(&self, residue: ResidueMode) -> DriveSummary {
        let drive: Vec<DriveVariant> = self
            .sweep
            .params()
            .iter()
            .zip(self.sweep.drive(residue))
            .map(|(p, f)| DriveVariant {
                stiffness_n_per_mm: p.stiffness_n_per_mm,
                natural_frequency_hz: p.natural_frequency_hz(),
                cycles: f.cycles,
                damage: f.damage,
                blocks_to_failure: f.blocks_to_failure,
            })
            .collect();
        let labels: Vec<LabelSummary> = self
            .labels
            .iter()
            .map(|acc| LabelSummary {
                label: acc.label.clone(),
                segments: acc.segments,
                duration_s: acc.duration_s,
                variants: self
                    .sweep
                    .params()
                    .iter()
                    .enumerate()
                    .map(|(i, p)| LabelVariant {
                        stiffness_n_per_mm: p.stiffness_n_per_mm,
                        natural_frequency_hz: p.natural_frequency_hz(),
                        aw_mps2: (acc.aw2_t[i] / acc.duration_s).sqrt(),
                        damage: acc.damage[i],
                        blocks_to_failure: blocks(acc.damage[i]),
                    })
                    .collect(),
            })
            .collect();
        let design = self
            .cfg
            .life_target_blocks
            .map(|target| design_answer(target, &labels));
        DriveSummary {
            samples: self.samples,
            segments: self.next_index,
            drive,
            labels,
            design,
        }
    }
}

/// Blocks to failure from the damage of one block (∞ when nothing was damaged).
pub fn blocks(damage: f64) -> f64 {
    if damage > 0.0 {
        1.0 / damage
    } else {
        f64::INFINITY
    }
}

/// Which variants reach `target` blocks on every label; among them the lowest mean a_w.
pub fn design_answer(target: f64, labels: &[LabelSummary]) -> DesignAnswer {
    let n = labels.first().map_or(0, |l| l.variants.len());
    let mut meeting = Vec::new();
    let mut best: Option<(f64, f64)> = None;
    for i in 0..n {
        if labels
            .iter()
            .all(|l| l.variants[i].blocks_to_failure >= target)
        {
            let k = labels[0].variants[i].stiffness_n_per_mm;
            let aw =
                labels.iter().map(|l| l.variants[i].aw_mps2).sum::<f64>() / labels.len() as f64;
            meeting.push(k);
            if best.is_none_or(|(_, b)| aw < b) {
                best = Some((k, aw));
            }
        }
    }
    DesignAnswer {
        life_target_blocks: target,
        meeting_target_n_per_mm: meeting,
        best_n_per_mm: best.map(|b| b.0),
        best_aw_mps2: best.map(|b| b.1),
    }
}
