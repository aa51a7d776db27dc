//! Per-segment streaming evaluation over a sweep of spring stiffnesses (the paper's Table 2,
//! produced sample by sample as the car drives).
//!
//! For every stiffness variant the measured lower-arm acceleration drives a quarter car; its
//! sprung-mass acceleration feeds the ISO 2631-1 measures (time-domain a_w, VDV, MTVV, and the
//! one-third-octave band method of the paper's Eq. 1) and its spring force the rainflow /
//! strain-life fatigue chain, and its spring deflection the suspension travel (static sag, the
//! deflection's extremes and r.m.s., bump-stop contacts for `travel_limit_mm`) — all variants
//! at once in [`Sweep`], which gives the scalar models'
//! results ([`crate::quarter_car::QuarterCar`], [`crate::iso2631::RideEvaluator`],
//! [`crate::iso2631::BandEvaluator`], [`crate::fatigue::SpringFatigue`]) bit for bit. The input
//! itself feeds [`SignalStats`] and [`Welch`]. Memory is bounded: nothing stores the signal.
//! Non-finite input samples are skipped and flag the segment (`non_finite_samples`), and so are
//! samples beyond the sensor range `max_abs_accel_mps2` (`out_of_range_samples`): a 1e160 spike
//! would otherwise overflow the sums of squares (a_w = 0, rms ∞). Bad rows of a replayed text
//! file (`BadRow` diagnostics) flag it `bad_rows`.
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
//!
//! **Where the car is.** GPS fixes and vehicle speed ([`SourceEvent::Fix`],
//! [`SourceEvent::Speed`]) go to [`Position`]: the distance driven per segment (`distance_m`,
//! `mean_speed_kmh`; per variant `damage_per_km = damage / (distance_m / 1000)` and
//! `km_to_failure = 1 / damage_per_km`, Miner's rule per kilometre of that road), the share of
//! the segment vouched for by fixes (`gps_fix_fraction`) and, with `segment = "route"`, the
//! sections of the route: a segment per visit (`section`, `lap`), opened and closed at the sample
//! after the fix that crossed the boundary (resolution: one fix interval).

use serde::Serialize;

use std::sync::Arc;

use super::analysis::AnalysisConfig;
use super::design::{self, decide, Candidate, LifeTarget};
use super::plausibility::Warning;
use super::position::{Position, Track};
use super::qa::{DropoutCheck, SegmentQa, QA_FAILED};
use super::route_file::{read_route_file, RouteFileError};
use super::spectra::{self, AccelLevels, SpectraSummary, VariantSpectra};
use crate::envelope::{Bin, Envelope};
use crate::evaluate::segment::{Decision, SegmentMode, SegmentSpec, Segmenter};
use crate::event::Sample;
use crate::event::{DiagnosticKind, SourceEvent};
use crate::fatigue::RangeHistogram;
use crate::iso2631::Comfort;
use crate::network::Model;
use crate::qa::{QaCleaner, QaDetector, QaMode};
use crate::quarter_car::QuarterCarParams;
use crate::rainflow::ResidueMode;
use crate::route::RouteChange;
use crate::spectra::LevelSpectra;
use crate::stats::SignalStats;
use crate::sweep::{Sweep, SweepError, VariantGrid, VariantIndex};
use crate::welch::{Welch, WelchError};

/// Errors building the evaluator (bad parameters; names the variant).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A variant's model or the shared fatigue / weighting setup (names the variant).
    #[error(transparent)]
    Sweep(#[from] SweepError),
    /// The input statistics' Welch estimator.
    #[error("analysis.welch_segment_len: {0}")]
    Welch(#[source] WelchError),
    /// A sample rate outside what the models are discretised for.
    #[error("sample rate {sample_rate_hz} Hz: springride evaluates 100–10000 Hz")]
    SampleRate { sample_rate_hz: f64 },
    /// The route file of `segment = "route"` (names the file and the feature).
    #[error("analysis.route_file: {0}")]
    Route(#[source] RouteFileError),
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
    /// The variant's place in the grid ([`AnalysisConfig::grid`]); not part of the JSON.
    #[serde(skip)]
    pub variant: VariantIndex,
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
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
    /// Static sag `m·g/k` of the spring under the sprung mass, mm: the travel used at rest,
    /// from the spring's free length ([`crate::evaluate::design::static_sag_mm`]).
    pub static_sag_mm: f64,
    /// Smallest dynamic spring deflection from static equilibrium in the segment, mm.
    /// **Sign: compression positive** (towards the bump stop) for all `deflection_*` fields, so
    /// a negative minimum is the largest extension (rebound) below the static position.
    pub deflection_min_mm: f64,
    /// Largest dynamic deflection (compression beyond static equilibrium), mm; the travel used
    /// from the free length is `static_sag_mm + deflection_max_mm`.
    pub deflection_max_mm: f64,
    /// R.m.s. dynamic deflection `√(Σd²/N)` over the segment's samples, mm.
    pub deflection_rms_mm: f64,
    /// Entries into bump-stop contact in the segment: samples where `static_sag_mm +
    /// deflection` exceeds `travel_limit_mm` whose predecessor (or the segment start, at rest)
    /// did not ([`crate::sweep::Travel`]); a car whose sag alone exceeds the limit counts one.
    pub bump_stop_contacts: u64,
    pub cycles: f64,
    pub damage: f64,
    pub blocks_to_failure: f64,
    /// Damage per kilometre driven in the segment (`damage / (distance_m / 1000)`); null where
    /// the segment's distance is unknown or under [`MIN_DISTANCE_M`].
    pub damage_per_km: Option<f64>,
    /// Kilometres of this road to failure, `1 / damage_per_km` (null as `damage_per_km`, and
    /// when nothing was damaged).
    pub km_to_failure: Option<f64>,
    /// Damage-equivalent load: the constant-amplitude spring-force range that does the
    /// segment's damage in `del_cycles` cycles (`(Σ nᵢ ΔFᵢ^m / N_eq)^(1/m)`,
    /// [`crate::evaluate::spectra`]), N; omitted with the spectra off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub del_n: Option<f64>,
    /// The DEL of the segment's count per km (`N_eq` cycles per km of road), N; omitted with
    /// the spectra off and where `damage_per_km` is null.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub del_n_per_km: Option<f64>,
    /// The load spectra (not part of the JSON: `spectra.parquet`, `summary.json`).
    #[serde(skip)]
    pub spectra: Option<Arc<VariantSpectra>>,
    /// Rainflow histogram of the nominal stress ranges (fixed bins, MPa).
    pub stress_range_histogram: RangeHistogram,
    /// a_w predicted by the configured network from (f_n, blocks_to_failure).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predicted_aw_mps2: Option<f64>,
    /// predicted − measured a_w.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predicted_minus_measured_mps2: Option<f64>,
    /// With a model: (f_n, blocks_to_failure) lies outside the model's training range, so the
    /// prediction is an extrapolation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub extrapolated: Option<bool>,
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
    /// Quality flags: `gaps`, `too_short`, `crc_errors`, `queue_drops`, `non_finite_samples`,
    /// `truncated`, `not_closed` (a crash file: never closed), `corrupt_chunk`, `out_of_range_samples`, `bad_rows`.
    pub quality: Vec<String>,
    /// What could not be read inside the segment (truncation, skipped chunks), with byte
    /// offsets and the log-time range lost.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub damage: Vec<String>,
    /// Samples skipped for being beyond `max_abs_accel_mps2` (omitted from JSON when 0).
    #[serde(skip_serializing_if = "is_zero")]
    pub out_of_range_samples: u64,
    /// Bad rows / lines of a replayed text file skipped in the segment (omitted when 0).
    #[serde(skip_serializing_if = "is_zero")]
    pub bad_rows: u64,
    /// Route segmentation: the section visited (its `name` in the route file; `label` is its
    /// road label); null otherwise.
    pub section: Option<String>,
    /// The visit of `section`, from 1, counted over the drive; null without a section.
    pub lap: Option<u32>,
    /// Distance driven in the segment, m: the vehicle speed integrated where it is known, else
    /// the GPS track (the core's `route::Odometer`); null without either.
    pub distance_m: Option<f64>,
    /// `distance_m` over the segment's duration, km/h.
    pub mean_speed_kmh: Option<f64>,
    /// Share of the segment's duration vouched for by accepted GPS fixes (each covers the time
    /// since the previous one, at most 1 s); null when the input has no fix.
    pub gps_fix_fraction: Option<f64>,
    /// Fixes rejected in the segment: a jump further than the car can drive (flag
    /// `gps_jumps`; omitted when 0).
    #[serde(skip_serializing_if = "is_zero")]
    pub gps_jumps: u64,
    /// `false` when the segment was not evaluated (`not_evaluated_reason` says why): then
    /// `variants` is empty (the long table's variant columns null).
    pub evaluated: bool,
    /// Why the segment was not evaluated; omitted when it was.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub not_evaluated_reason: Option<NotEvaluated>,
    pub input: InputStats,
    pub variants: Vec<VariantReport>,
    /// The load-data quality checks ([`SegmentQa`]; `[analysis.qa]`).
    pub qa: SegmentQa,
    /// `--qa exclude`: flagged samples replaced by linear interpolation before the models saw
    /// them (omitted in `report` mode).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub qa_replaced_samples: Option<u64>,
    /// Bounded plot data for the HTML report (not part of the JSON interface).
    #[serde(skip)]
    pub plots: SegmentPlots,
    /// The measured acceleration's time-at-level (not part of the JSON interface).
    #[serde(skip)]
    pub accel_levels: Option<Arc<AccelLevels>>,
}

/// Why a segment was not evaluated ([`SegmentReport::not_evaluated_reason`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NotEvaluated {
    /// Shorter than `min_segment_s` (flag `too_short`).
    TooShort,
    /// Every sample was skipped: beyond `max_abs_accel_mps2` or not finite (flags
    /// `out_of_range_samples` / `non_finite_samples`); nothing to evaluate, so no a_w 0 and
    /// "not uncomfortable".
    NoUsableSamples,
}

impl NotEvaluated {
    /// The reason in words (the console report, the log).
    pub fn text(self) -> &'static str {
        match self {
            NotEvaluated::TooShort => "shorter than the minimum segment length",
            NotEvaluated::NoUsableSamples => {
                "no usable sample (every one beyond max_abs_accel_mps2 or not finite)"
            }
        }
    }
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Plot data of a segment: a min/max envelope of the input and its Welch PSD.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SegmentPlots {
    pub envelope: Vec<Bin>,
    /// The segment's GPS track, (latitude, longitude) in degrees, thinned to at most
    /// [`Track::MAX_POINTS`] (+ the last fix).
    pub track: Vec<(f64, f64)>,
    /// (frequency Hz, PSD (m/s²)²/Hz), up to 100 Hz.
    pub psd: Vec<(f64, f64)>,
}

/// Whole-drive damage per variant (continuous chain, residue carried across segments).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriveVariant {
    /// The variant's place in the grid ([`AnalysisConfig::grid`]); not part of the JSON.
    #[serde(skip)]
    pub variant: VariantIndex,
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
    pub natural_frequency_hz: f64,
    pub cycles: f64,
    pub damage: f64,
    pub blocks_to_failure: f64,
    /// The drive's damage-equivalent load (the drive chain's cycles), N (omitted with the
    /// spectra off).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub del_n: Option<f64>,
    /// The DEL of the drive's count per km (`N_eq` cycles per km driven), N (omitted with the
    /// spectra off or without a distance).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub del_n_per_km: Option<f64>,
    /// The drive's spectra: the drive chain's matrices, the segments' level spectra summed.
    #[serde(skip)]
    pub spectra: Option<Arc<VariantSpectra>>,
}

/// Per road label and variant: the paper's Table 2 row entries.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelVariant {
    /// The variant's place in the grid ([`AnalysisConfig::grid`]); not part of the JSON.
    #[serde(skip)]
    pub variant: VariantIndex,
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
    pub natural_frequency_hz: f64,
    pub aw_mps2: f64,
    pub damage: f64,
    pub blocks_to_failure: f64,
    /// Extremes of the dynamic deflection over the label's segments, mm, compression positive
    /// (the segments' [`VariantReport::deflection_min_mm`] / `deflection_max_mm`).
    pub deflection_min_mm: f64,
    pub deflection_max_mm: f64,
    /// Bump-stop contacts summed over the label's segments.
    pub bump_stop_contacts: u64,
    /// The label's damage per km (`damage / distance_km`); null without a distance.
    pub damage_per_km: Option<f64>,
    /// Kilometres of this road to failure, `1 / damage_per_km`.
    pub km_to_failure: Option<f64>,
    /// The label's damage-equivalent load (its segments' cycles), N; omitted with the spectra
    /// off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub del_n: Option<f64>,
    /// The DEL of the label's count per km, N; omitted with the spectra off or without a
    /// distance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub del_n_per_km: Option<f64>,
}

/// One road label's aggregate over its evaluated segments.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelSummary {
    pub label: String,
    pub segments: u64,
    pub duration_s: f64,
    /// Kilometres driven in the label's evaluated segments; null when any of them has no
    /// distance (a per-km figure over part of the damage would be wrong).
    pub distance_km: Option<f64>,
    pub variants: Vec<LabelVariant>,
}

/// Whole-drive summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriveSummary {
    pub samples: u64,
    pub segments: u64,
    /// Kilometres driven over the whole drive, in segments or not (null when no input has a
    /// fix or a speed).
    pub distance_km: Option<f64>,
    pub drive: Vec<DriveVariant>,
    pub labels: Vec<LabelSummary>,
    /// Implausible settings (once per run, naming the variants).
    pub warnings: Vec<Warning>,
    /// The design decision, when a life target is set.
    pub design: Option<design::Decision>,
    /// Every input damage of the drive (a truncated file, a skipped chunk), `<input>: <what>`
    /// in the order read: the whole-drive results cover those inputs, and damage outside every
    /// segment (between listed segments, after the last one) is flagged on no segment but here.
    /// Omitted from the JSON when empty.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub input_damage: Vec<String>,
    /// Bad rows / lines of replayed text files skipped over the drive, inside segments or not
    /// (omitted when 0).
    #[serde(skip_serializing_if = "is_zero")]
    pub bad_rows: u64,
    /// Segments flagged `qa_failed`, left out of the labels and the design decision (omitted
    /// when none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub qa_failed_segments: Vec<u64>,
    /// The drive's load spectra in compact form (omitted with the spectra off).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spectra: Option<SpectraSummary>,
}

/// Running values of one variant (see [`Evaluator::snapshot`]); field names are those of the
/// `/live/metrics` JSON Schema (`docs/foxglove/live-metrics.schema.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunningVariant {
    /// The variant's place in the grid ([`AnalysisConfig::grid`]); not part of the JSON.
    #[serde(skip)]
    pub variant: VariantIndex,
    pub stiffness_n_per_mm: f64,
    pub natural_frequency_hz: f64,
    /// Running a_w of the open segment ([`Sweep::running_aw_mps2`]), m/s²; `None` outside one.
    pub segment_aw_mps2: Option<f64>,
    /// Whole drive so far, residue closed as at the drive's end ([`Sweep::drive`]).
    pub drive_cycles: f64,
    pub drive_damage: f64,
    /// `1 / drive_damage` (∞, JSON null, while nothing is damaged).
    pub drive_blocks_to_failure: f64,
}

/// The evaluator's running state: what a live view shows between segment results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunningSnapshot {
    /// Samples evaluated so far.
    pub samples: u64,
    /// Segments closed so far.
    pub segments_closed: u64,
    /// Index and label of the open segment, if one is open.
    pub segment: Option<u64>,
    pub segment_label: Option<String>,
    /// Samples in the open segment so far.
    pub segment_samples: u64,
    pub variants: Vec<RunningVariant>,
}

/// Accumulators of one label for Table 2.
#[derive(Debug, Clone)]
struct LabelAcc {
    label: String,
    segments: u64,
    duration_s: f64,
    /// Σ distance of the label's segments, m; `None` once one of them has none.
    distance_m: Option<f64>,
    aw2_t: Vec<f64>,
    damage: Vec<f64>,
    defl_min_mm: Vec<f64>,
    defl_max_mm: Vec<f64>,
    contacts: Vec<u64>,
    /// Σ n ΔF^m of the label's segments (NaN with the spectra off).
    del_sum: Vec<f64>,
}

/// The open segment.
#[derive(Debug, Clone)]
struct OpenSegment {
    label: String,
    /// Route mode: the section visited.
    section: Option<String>,
    lap: Option<u32>,
    /// The input's distance when the segment opened, m.
    distance_start_m: Option<f64>,
    /// Σ [`FixEffect::covered_s`](super::position::FixEffect::covered_s) of the segment's fixes.
    fix_covered_s: f64,
    gps_jumps: u64,
    /// The route visit ended for want of fixes.
    gps_lost: bool,
    track: Track,
    start_s: f64,
    last_s: f64,
    samples: u64,
    gaps: u64,
    missing: u64,
    crc_errors: u64,
    drops: u64,
    /// Non-finite input samples skipped.
    non_finite: u64,
    /// The input file ends early inside this segment.
    truncated: bool,
    /// The input was never closed (a crash file): the drive ends up to a flush early.
    not_closed: bool,
    /// Corrupt chunks of the input skipped inside this segment.
    corrupt_chunks: u64,
    /// What the reader could not read, in words with byte offsets.
    damage: Vec<String>,
    /// Samples beyond the sensor range skipped.
    out_of_range: u64,
    /// Bad text rows skipped.
    bad_rows: u64,
    stats: SignalStats,
    welch: Welch,
    envelope: Envelope,
    /// The load-data quality checks of the segment's samples (`None`: `--qa off`).
    qa: Option<QaDetector>,
    /// `--qa exclude`: the delay line that interpolates flagged samples.
    cleaner: Option<QaCleaner>,
    dropouts: DropoutCheck,
}

/// The streaming evaluator: feed it [`SourceEvent`]s, get a [`SegmentReport`] the moment a
/// segment ends. Synchronous and deterministic: `run` (live) and `analyze` (replay) share it.
#[derive(Debug)]
pub struct Evaluator {
    cfg: AnalysisConfig,
    sample_rate_hz: f64,
    /// The variants' grid: the sweep's variants are its damper-major order.
    grid: VariantGrid,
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
    /// Input damage reported while no segment was open (flags the next one).
    pending_damage: Vec<DiagnosticKind>,
    warnings: Vec<Warning>,
    /// Bad rows seen while no segment was open; they flag the next segment.
    pending_bad_rows: u64,
    /// The label of the input being read (names its damage in [`DriveSummary::input_damage`]).
    input_label: String,
    /// [`DriveSummary::input_damage`] and [`DriveSummary::bad_rows`] so far.
    input_damage: Vec<String>,
    bad_rows: u64,
    /// The first extrapolated prediction was logged.
    extrapolation_warned: bool,
    /// For [`Evaluator::for_one_input`]: the drive chain is off and its input is kept here
    /// (the samples [`Sweep::push`] took, in order) for [`Evaluator::absorb_input`].
    drive_tape: Option<Vec<f64>>,
    /// Where the car is: distance, fixes, the route's sections.
    position: Position,
    /// Visits per section so far (the segments' `lap`).
    laps: std::collections::BTreeMap<String, u32>,
    /// Distance of the inputs finished so far, m (`None` while none had one).
    distance_done_m: Option<f64>,
    /// [`DriveSummary::qa_failed_segments`] so far.
    qa_failed: Vec<u64>,
    /// The segments' level spectra summed per variant, and their acceleration time-at-level
    /// (the drive's), with the spectra on.
    drive_levels: Vec<Option<LevelSpectra>>,
    drive_accel: Option<AccelLevels>,
    /// [`Evaluator::push_samples`]' scratch: the accelerations and times of a stretch of
    /// plain samples.
    plain_accel: Box<[f64; PLAIN_RUN]>,
    plain_t: Box<[f64; PLAIN_RUN]>,
}

/// The most samples [`Evaluator::push_samples`] feeds in one stretch.
const PLAIN_RUN: usize = 256;

/// What an input evaluated alone ([`Evaluator::for_one_input`]) leaves for the drive-level
/// state that crosses inputs, merged in input order by [`Evaluator::absorb_input`].
#[derive(Debug, Clone, Default)]
pub struct InputTail {
    /// The samples the whole-drive chain takes (finite, within the sensor range), in order.
    pub drive_accel_mps2: Vec<f64>,
    /// Samples seen (as [`DriveSummary::samples`]).
    pub samples: u64,
    /// Input damage and bad rows seen after the input's last segment closed: they flag the
    /// next segment, which may be in a later input.
    pending_damage: Vec<DiagnosticKind>,
    pending_bad_rows: u64,
    /// The input's damage and bad rows for the drive's totals ([`DriveSummary::input_damage`],
    /// [`DriveSummary::bad_rows`]).
    input_damage: Vec<String>,
    bad_rows: u64,
    /// The input's distance, m (as [`DriveSummary::distance_km`]).
    distance_m: Option<f64>,
}

/// The shortest segment distance a per-km figure is given for, m.
pub const MIN_DISTANCE_M: f64 = 1.0;

/// `damage / km` and `1 / that`, for a distance of at least [`MIN_DISTANCE_M`].
fn per_km(damage: f64, distance_m: Option<f64>) -> (Option<f64>, Option<f64>) {
    match distance_m.filter(|d| *d >= MIN_DISTANCE_M) {
        Some(d) => {
            let per_km = damage / (d / 1000.0);
            (Some(per_km), Some(blocks(per_km)))
        }
        None => (None, None),
    }
}

/// Adds two optional distances (unknown when either is).
fn add_distance(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    Some(a? + b?)
}

/// The quality flags in the order [`SegmentReport::quality`] lists them.
const QUALITY_ORDER: [&str; 13] = [
    "gaps",
    "crc_errors",
    "queue_drops",
    "non_finite_samples",
    "truncated",
    "not_closed",
    "corrupt_chunk",
    "out_of_range_samples",
    "bad_rows",
    "gps_lost",
    "gps_jumps",
    QA_FAILED,
    "too_short",
];

/// Sets quality flag `name` (if not set yet) at its place in [`QUALITY_ORDER`].
fn set_flag(quality: &mut Vec<String>, name: &str) {
    if quality.iter().any(|q| q == name) {
        return;
    }
    let rank = |q: &str| QUALITY_ORDER.iter().position(|o| *o == q);
    let at = quality
        .iter()
        .position(|q| rank(q) > rank(name))
        .unwrap_or(quality.len());
    quality.insert(at, name.to_string());
}

impl Evaluator {
    /// Build the sweep. `specs` come from a segments file (they override `cfg.segment`).
    pub fn new(
        cfg: &AnalysisConfig,
        sample_rate_hz: f64,
        specs: Option<Vec<SegmentSpec>>,
        model: Option<Model>,
    ) -> Result<Self, PipelineError> {
        Self::build(cfg, sample_rate_hz, specs, model, true)
    }

    /// An evaluator for one input of several evaluated in parallel: as [`Evaluator::new`]
    /// (without logging the plausibility warnings again), but the whole-drive chain, the one
    /// state that crosses inputs, is left to [`Evaluator::absorb_input`] of the run's
    /// evaluator, which takes this input's [`InputTail`] in input order. Its segments are
    /// numbered from 0 (renumbered there).
    pub fn for_one_input(
        cfg: &AnalysisConfig,
        sample_rate_hz: f64,
        specs: Option<Vec<SegmentSpec>>,
        model: Option<Model>,
    ) -> Result<Self, PipelineError> {
        let mut e = Self::build(cfg, sample_rate_hz, specs, model, false)?;
        e.sweep = e.sweep.with_parts(true, false);
        e.drive_tape = Some(Vec::new());
        Ok(e)
    }

    /// For a [`Evaluator::for_one_input`] evaluator: keep the drive chain's input in `tape`
    /// (emptied first), a buffer an earlier input's [`Evaluator::absorb_input`] returned, so
    /// its pages are not allocated (and zeroed by the kernel) again for every input.
    pub fn reuse_drive_tape(&mut self, mut tape: Vec<f64>) {
        if let Some(t) = self.drive_tape.as_mut() {
            tape.clear();
            *t = tape;
        }
    }

    /// For a [`Evaluator::for_one_input`] evaluator: the drive chain's input kept since the
    /// last call (the samples in order), replaced by `spare` (emptied first); for
    /// [`Evaluator::absorb_drive`] while the input is still being read.
    pub fn take_drive_tape(&mut self, mut spare: Vec<f64>) -> Vec<f64> {
        spare.clear();
        match self.drive_tape.as_mut() {
            Some(t) => std::mem::replace(t, spare),
            None => Vec::new(),
        }
    }

    /// Runs the next input's drive-chain samples ([`Evaluator::take_drive_tape`]) through the
    /// whole-drive chain, in order, before its [`Evaluator::absorb_input`] (which runs the
    /// rest): the drive chain sees the samples of one input after another either way.
    pub fn absorb_drive(&mut self, accel_mps2: &[f64]) {
        self.sweep.push_drive(accel_mps2);
    }

    fn build(
        cfg: &AnalysisConfig,
        sample_rate_hz: f64,
        specs: Option<Vec<SegmentSpec>>,
        model: Option<Model>,
        log_warnings: bool,
    ) -> Result<Self, PipelineError> {
        // Checked here, once, so the error names the rate and not a stiffness variant.
        if !(100.0..=10_000.0).contains(&sample_rate_hz) {
            return Err(PipelineError::SampleRate { sample_rate_hz });
        }
        let cars = cfg.variants();
        let warnings = super::plausibility::check(&cars, sample_rate_hz, cfg.travel_limit_mm);
        for w in warnings.iter().filter(|_| log_warnings) {
            tracing::warn!(kind = w.kind, "{}", w.message);
        }
        let mut sweep = Sweep::new(&cars, &cfg.fatigue(), cfg.weighting, sample_rate_hz)?
            .with_travel_limit_mm(cfg.travel_limit_mm);
        if let Some(p) = cfg.spectra.params(&cfg.material) {
            sweep = sweep.with_spectra(
                &p,
                cfg.spectra.reference_n,
                cfg.spectra.accel_bin_width_mps2,
            );
        }
        let welch =
            Welch::new(sample_rate_hz, cfg.welch_segment_len).map_err(PipelineError::Welch)?;
        let route = match (&cfg.segment, &cfg.route_file) {
            (SegmentMode::Route, Some(p)) => {
                Some(read_route_file(p).map_err(PipelineError::Route)?)
            }
            _ => None,
        };
        Ok(Evaluator {
            cfg: cfg.clone(),
            sample_rate_hz,
            grid: cfg.grid(),
            sweep,
            welch,
            segmenter: Segmenter::new(cfg.segment, cfg.segment_s, specs)
                .with_route_outside(cfg.route_outside),
            open: None,
            t0_s: None,
            next_index: 0,
            samples: 0,
            labels: Vec::new(),
            model,
            pending_damage: Vec::new(),
            warnings,
            pending_bad_rows: 0,
            input_label: String::new(),
            input_damage: Vec::new(),
            bad_rows: 0,
            extrapolation_warned: false,
            drive_tape: None,
            position: Position::new(route, cfg.max_gps_outage_s),
            laps: Default::default(),
            distance_done_m: None,
            qa_failed: Vec::new(),
            drive_levels: vec![None; cars.len()],
            drive_accel: cfg
                .spectra
                .enabled
                .then(|| AccelLevels::new(cfg.spectra.accel_bin_width_mps2)),
            plain_accel: Box::new([0.0; PLAIN_RUN]),
            plain_t: Box::new([0.0; PLAIN_RUN]),
        })
    }

    /// End of an input evaluated by a [`Evaluator::for_one_input`] evaluator: closes the open
    /// segment and returns it with what the run's evaluator needs from this input.
    pub fn finish_input(mut self) -> (Option<SegmentReport>, InputTail) {
        let last = self.close_segment();
        let distance_m = self.position.distance_m();
        let tail = InputTail {
            distance_m,
            drive_accel_mps2: self.drive_tape.take().unwrap_or_default(),
            samples: self.samples,
            pending_damage: std::mem::take(&mut self.pending_damage),
            pending_bad_rows: std::mem::take(&mut self.pending_bad_rows),
            input_damage: std::mem::take(&mut self.input_damage),
            bad_rows: self.bad_rows,
        };
        (last, tail)
    }

    /// Takes the next input's results, evaluated alone by a [`Evaluator::for_one_input`]
    /// evaluator (`reports` in their order, then `tail`), as if this evaluator had evaluated
    /// the input itself after the inputs it took before: the segments are renumbered, input
    /// damage and bad rows left pending by earlier inputs flag the first segment, the labels'
    /// sums take the segments in order and the drive chain runs over the input's samples, so
    /// every result is bit for bit that of [`Evaluator::begin_input`] + [`Evaluator::push_event`]
    /// over the same inputs. Call it without an open segment (only `absorb_input` fed this
    /// evaluator). `tail` is `None` for an input whose reading failed after `reports`.
    ///
    /// Returns the tail's drive-chain buffer, emptied, for [`Evaluator::reuse_drive_tape`].
    pub fn absorb_input(
        &mut self,
        reports: &mut [SegmentReport],
        tail: Option<InputTail>,
    ) -> Option<Vec<f64>> {
        debug_assert!(self.open.is_none());
        for (k, seg) in reports.iter_mut().enumerate() {
            if k == 0 {
                for kind in self.pending_damage.drain(..) {
                    if let Some((text, flag)) = damage_text(&kind) {
                        seg.damage.insert(0, text);
                        set_flag(&mut seg.quality, flag);
                    }
                }
                let bad = std::mem::take(&mut self.pending_bad_rows);
                if bad > 0 {
                    seg.bad_rows += bad;
                    set_flag(&mut seg.quality, "bad_rows");
                }
            }
            seg.segment = self.next_index;
            self.next_index += 1;
            if let Some(section) = &seg.section {
                seg.lap = Some(self.next_lap(section));
            }
            let qa_failed = seg.quality.iter().any(|q| q == QA_FAILED);
            if qa_failed {
                self.qa_failed.push(seg.segment);
            }
            if seg.evaluated && !qa_failed {
                // As `close_segment` computes it.
                let duration_s = seg.samples as f64 * (1.0 / self.sample_rate_hz);
                self.add_to_label(&seg.label, duration_s, seg.distance_m, &seg.variants);
            }
            if seg.evaluated {
                self.add_to_drive_spectra(&seg.variants, seg.accel_levels.as_deref());
            }
        }
        let tail = tail?;
        if !reports.is_empty() {
            self.pending_damage.clear();
            self.pending_bad_rows = 0;
        }
        self.pending_damage.extend(tail.pending_damage);
        self.pending_bad_rows += tail.pending_bad_rows;
        self.input_damage.extend(tail.input_damage);
        self.bad_rows += tail.bad_rows;
        self.samples += tail.samples;
        self.add_input_distance(tail.distance_m);
        self.sweep.push_drive(&tail.drive_accel_mps2);
        let mut tape = tail.drive_accel_mps2;
        tape.clear();
        Some(tape)
    }

    /// The implausible-car warnings of the configured variants.
    pub fn warnings(&self) -> &[Warning] {
        &self.warnings
    }

    /// The variants' parameters, in sweep order (damper-major grid).
    pub fn variants(&self) -> &[QuarterCarParams] {
        self.sweep.params()
    }

    /// The variants' grid ([`AnalysisConfig::grid`]): [`Self::variants`] in its order.
    pub fn grid(&self) -> &VariantGrid {
        &self.grid
    }

    /// The sample rate the models were discretised at.
    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    /// A new input (file or live run) begins; its segments are labelled `label` unless markers
    /// or a segments file say otherwise. Closes the open segment.
    pub fn begin_input(&mut self, label: &str) -> Option<SegmentReport> {
        let closed = self.close_segment();
        let done = self.position.distance_m();
        self.add_input_distance(done);
        self.position.begin_input();
        self.segmenter.begin_input(label);
        self.input_label = label.to_owned();
        self.t0_s = None;
        closed
    }

    /// Feed one event; returns the report of a segment that this event closed.
    ///
    /// Inlined, so that a sample goes to [`Self::push_sample`]'s inlined common case in the
    /// caller's loop (no call); every other event is out of line.
    #[inline]
    pub fn push_event(&mut self, ev: &SourceEvent) -> Option<SegmentReport> {
        match ev {
            SourceEvent::Sample(s) => self.push_sample(s),
            other => self.push_other(other),
        }
    }

    /// [`Self::push_event`] for everything but a sample.
    #[inline(never)]
    fn push_other(&mut self, ev: &SourceEvent) -> Option<SegmentReport> {
        match ev {
            SourceEvent::Sample(s) => self.push_sample(s),
            SourceEvent::Marker(m) => {
                self.segmenter.marker(&m.label);
                None
            }
            SourceEvent::Fix(f) => {
                let effect = self.position.fix(f);
                if let Some(open) = self.open.as_mut() {
                    open.fix_covered_s += effect.covered_s;
                    open.gps_jumps += u64::from(!effect.accepted);
                    if effect.accepted {
                        open.track.push(f.lat_deg, f.lon_deg);
                    }
                }
                for change in [effect.lost, effect.change].into_iter().flatten() {
                    self.route_change(change);
                }
                self.check_distance();
                None
            }
            SourceEvent::Speed(s) => {
                self.position.speed(s);
                self.check_distance();
                None
            }
            SourceEvent::Diagnostic(d) => {
                if d.kind == DiagnosticKind::BadRow {
                    self.bad_rows += 1;
                    match self.open.as_mut() {
                        Some(open) => open.bad_rows += 1,
                        None => self.pending_bad_rows += 1,
                    }
                    return None;
                }
                if let Some((text, _)) = damage_text(&d.kind) {
                    self.input_damage
                        .push(format!("{}: {text}", self.input_label));
                }
                if self.open.is_none()
                    && matches!(
                        d.kind,
                        DiagnosticKind::Truncated { .. }
                            | DiagnosticKind::NotClosed
                            | DiagnosticKind::CorruptChunk { .. }
                    )
                {
                    // Input damage before a segment opened: it belongs to the next segment.
                    self.pending_damage.push(d.kind.clone());
                }
                if let Some(open) = self.open.as_mut() {
                    Self::note_damage(open, &d.kind);
                    match &d.kind {
                        DiagnosticKind::Gap { missing, .. } => {
                            open.gaps += 1;
                            open.missing += missing;
                            open.dropouts.check.add(open.last_s);
                            open.dropouts.missing_samples += missing;
                        }
                        DiagnosticKind::Reconnected { .. } => {
                            open.gaps += 1;
                            open.dropouts.check.add(open.last_s);
                        }
                        DiagnosticKind::CrcError => open.crc_errors += 1,
                        DiagnosticKind::QueueDrop { count } => open.drops += count,
                        _ => {}
                    }
                }
                None
            }
        }
    }

    /// Route mode: the car entered or left a section; the next sample opens or closes its
    /// segment.
    fn route_change(&mut self, change: RouteChange) {
        match change {
            RouteChange::Enter { section, .. } => {
                if let Some((name, label)) = self.position.section(section) {
                    let (name, label) = (name.to_string(), label.to_string());
                    self.segmenter.enter(&name, &label);
                }
            }
            RouteChange::Leave => self.segmenter.leave(),
            RouteChange::Lost { .. } => {
                if let Some(open) = self.open.as_mut() {
                    open.gps_lost = true;
                }
                self.segmenter.leave();
            }
        }
    }

    /// Distance mode: ask for the next segment once the open one has `segment_m`.
    fn check_distance(&mut self) {
        if self.cfg.segment != SegmentMode::Distance {
            return;
        }
        let (Some(open), Some(now)) = (self.open.as_ref(), self.position.distance_m()) else {
            return;
        };
        if now - open.distance_start_m.unwrap_or(0.0) >= self.cfg.segment_m {
            self.segmenter.distance_reached();
        }
    }

    /// The next lap of `section` over the drive.
    fn next_lap(&mut self, section: &str) -> u32 {
        let lap = self.laps.entry(section.to_string()).or_insert(0);
        *lap += 1;
        *lap
    }

    fn add_input_distance(&mut self, d: Option<f64>) {
        if let Some(d) = d {
            self.distance_done_m = Some(self.distance_done_m.unwrap_or(0.0) + d);
        }
    }

    /// Flag input damage (a truncated file, a skipped chunk) on a segment.
    fn note_damage(open: &mut OpenSegment, kind: &DiagnosticKind) {
        if let Some((text, _)) = damage_text(kind) {
            open.damage.push(text);
        }
        match kind {
            DiagnosticKind::Truncated { .. } => open.truncated = true,
            DiagnosticKind::NotClosed => open.not_closed = true,
            DiagnosticKind::CorruptChunk { .. } => open.corrupt_chunks += 1,
            _ => {}
        }
    }

    /// Feed one sample (the hot path).
    ///
    /// The common case, no segment boundary, returns a literal `None`: returning a variable
    /// of this type copies the whole report-sized value on every sample, even when it is
    /// `None` (it was about 3 % of an `analyze`). Inlined with the segment decision's
    /// common case; a boundary and the route's outage check are out of line.
    #[inline(always)]
    pub fn push_sample(&mut self, s: &Sample) -> Option<SegmentReport> {
        if self.position.outage_armed() {
            self.check_outage(s);
        }
        let t = s.time_s();
        let t0 = *self.t0_s.get_or_insert(t);
        match self.segmenter.decide(t - t0) {
            Decision::Continue => {
                self.feed_sample(s.az_mps2, t - t0);
                None
            }
            d => self.boundary(d, s.az_mps2, t - t0),
        }
    }

    /// Feed a run of samples, in order, as [`Self::push_sample`] of each, handing every report
    /// a sample closes to `emit`. The samples that take the common path — a segment open and
    /// its sample times strictly inside the segmenter's window
    /// ([`Segmenter::continuing`]), finite and within the sensor range, no route outage due,
    /// no `--qa exclude` delay line — go to the input statistics, the Welch estimator, the
    /// envelope and the sweep a stretch at a time ([`Sweep::push_slice`]); every other one
    /// (a boundary, a non-finite or out-of-range value, the input's first sample) goes through
    /// [`Self::push_sample`] at its place. Each model sees the same samples in the same order
    /// as one call per sample, so every result is bit for bit the same.
    pub fn push_samples(&mut self, run: &[Sample], mut emit: impl FnMut(SegmentReport)) {
        let mut i = 0;
        while i < run.len() {
            let n = self.plain_prefix(&run[i..]);
            if n > 0 {
                self.feed_plain(n);
                i += n;
                continue;
            }
            if let Some(seg) = self.push_sample(&run[i]) {
                emit(seg);
            }
            i += 1;
        }
    }

    /// How many samples at the start of `run` (at most [`PLAIN_RUN`]) take
    /// [`Self::push_samples`]'s common path; their accelerations and times (s from the input's
    /// first sample) are left in [`Self::plain_accel`] and [`Self::plain_t`].
    #[inline]
    fn plain_prefix(&mut self, run: &[Sample]) -> usize {
        let (Some(t0), Some(open)) = (self.t0_s, self.open.as_ref()) else {
            return 0;
        };
        if open.cleaner.is_some() {
            return 0;
        }
        let (lo, hi) = self.segmenter.continuing();
        let max_abs = self.cfg.max_abs_accel_mps2;
        let armed = self.position.outage_armed();
        let (accel, times) = (&mut *self.plain_accel, &mut *self.plain_t);
        let mut n = 0;
        for (s, (a_k, t_k)) in run.iter().zip(accel.iter_mut().zip(times.iter_mut())) {
            let t = s.time_s() - t0;
            let a = s.az_mps2;
            // False at a NaN anywhere: such a sample takes `push_sample`, as do the ones
            // `feed_sample` skips.
            let plain = t > lo && t < hi && a.is_finite() && a.abs() <= max_abs;
            if !plain {
                break;
            }
            if armed && self.position.outage_due(data_time_ns(s)) {
                break;
            }
            *a_k = a;
            *t_k = t;
            n += 1;
        }
        n
    }

    /// [`Self::feed_sample`] of the `n` samples [`Self::plain_prefix`] found, each model over
    /// them in one loop.
    fn feed_plain(&mut self, n: usize) {
        let open = self
            .open
            .as_mut()
            .expect("plain samples need an open segment");
        let (a, t) = (&self.plain_accel[..n], &self.plain_t[..n]);
        self.samples += n as u64;
        open.samples += n as u64;
        open.last_s = t[n - 1];
        if let Some(qa) = open.qa.as_mut() {
            qa.push_run(a, t);
        }
        for &a in a {
            open.stats.push(a);
        }
        for &a in a {
            open.welch.push(a);
        }
        for (&a, &t) in a.iter().zip(t) {
            open.envelope.push(t, a);
        }
        self.sweep.push_slice(a, true);
        if let Some(tape) = self.drive_tape.as_mut() {
            tape.extend_from_slice(a);
        }
    }

    /// Route mode, the outage deadline armed: whether the fixes stopped by the sample's time.
    #[inline(never)]
    fn check_outage(&mut self, s: &Sample) {
        let host = data_time_ns(s);
        if self.position.outage_due(host) {
            if let Some(lost) = self.position.check_outage(host) {
                self.route_change(lost);
            }
        }
    }

    /// [`Self::push_sample`] at a segment boundary (`d` is not `Continue`): the sample `a`
    /// (m/s²) at `t_s` from the input's first sample.
    #[inline(never)]
    fn boundary(&mut self, d: Decision, a: f64, t_s: f64) -> Option<SegmentReport> {
        match d {
            Decision::Continue => {
                self.feed_sample(a, t_s);
                None
            }
            Decision::Start { label, section } => {
                let closed = self.close_segment();
                let mut open = self.new_segment(label, section, t_s);
                for kind in self.pending_damage.drain(..) {
                    Self::note_damage(&mut open, &kind);
                }
                self.open = Some(open);
                self.sweep.start_segment();
                self.feed_sample(a, t_s);
                closed
            }
            Decision::Outside => {
                let closed = self.close_segment();
                self.feed_sample(a, t_s);
                closed
            }
        }
    }

    /// [`Self::push_sample`] after the segment decision: acceleration `a` (m/s²) at `t_s`
    /// from the input's first sample.
    #[inline(always)]
    fn feed_sample(&mut self, a: f64, t_s: f64) {
        self.samples += 1;
        if let Some(open) = self.open.as_mut() {
            open.samples += 1;
            open.last_s = t_s;
            if !a.is_finite() {
                // A model fed NaN stays NaN: skip the sample, flag the segment.
                open.non_finite += 1;
                return;
            }
            if a.abs() > self.cfg.max_abs_accel_mps2 {
                open.out_of_range += 1;
                return;
            }
            if let Some(qa) = open.qa.as_mut() {
                let flagged = qa.push(a, t_s);
                // `exclude` (the cleaner is there only with the checks).
                if let Some(cleaner) = open.cleaner.as_mut() {
                    let pending = qa.pending_from();
                    let (stats, welch, envelope) =
                        (&mut open.stats, &mut open.welch, &mut open.envelope);
                    let (sweep, tape) = (&mut self.sweep, &mut self.drive_tape);
                    cleaner.push(a, t_s, flagged, pending, |y, t| {
                        feed_clean(stats, welch, envelope, sweep, tape, y, t)
                    });
                    return;
                }
            }
            open.stats.push(a);
            open.welch.push(a);
            open.envelope.push(t_s, a);
            self.sweep.push(a, true);
        } else if a.is_finite() && a.abs() <= self.cfg.max_abs_accel_mps2 {
            self.sweep.push(a, false);
        } else {
            return;
        }
        if let Some(tape) = self.drive_tape.as_mut() {
            tape.push(a);
        }
    }

    fn new_segment(&mut self, label: String, section: Option<String>, start_s: f64) -> OpenSegment {
        let lap = section.as_deref().map(|s| self.next_lap(s));
        OpenSegment {
            section,
            lap,
            distance_start_m: self.position.distance_m(),
            fix_covered_s: 0.0,
            gps_jumps: 0,
            gps_lost: false,
            track: Track::default(),
            out_of_range: 0,
            bad_rows: std::mem::take(&mut self.pending_bad_rows),
            label,
            start_s,
            last_s: start_s,
            samples: 0,
            gaps: 0,
            missing: 0,
            crc_errors: 0,
            drops: 0,
            non_finite: 0,
            truncated: false,
            not_closed: false,
            corrupt_chunks: 0,
            damage: Vec::new(),
            stats: SignalStats::new(),
            welch: self.welch.clone(),
            envelope: Envelope::new(1000),
            qa: (self.cfg.qa.mode != QaMode::Off)
                .then(|| QaDetector::new(&self.cfg.qa, self.cfg.max_abs_accel_mps2)),
            cleaner: (self.cfg.qa.mode == QaMode::Exclude)
                .then(|| QaCleaner::new(self.cfg.qa.max_interp_samples)),
            dropouts: DropoutCheck::default(),
        }
    }

    /// Close the open segment now (e.g. end of input) and report it.
    pub fn close_segment(&mut self) -> Option<SegmentReport> {
        if let Some(open) = self.open.as_mut() {
            if let Some(cleaner) = open.cleaner.as_mut() {
                let (stats, welch, envelope) =
                    (&mut open.stats, &mut open.welch, &mut open.envelope);
                let (sweep, tape) = (&mut self.sweep, &mut self.drive_tape);
                cleaner.flush(|y, t| feed_clean(stats, welch, envelope, sweep, tape, y, t));
            }
        }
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
        if open.truncated {
            quality.push("truncated".to_string());
        }
        if open.not_closed {
            quality.push("not_closed".to_string());
        }
        if open.corrupt_chunks > 0 {
            quality.push("corrupt_chunk".to_string());
        }
        if open.out_of_range > 0 {
            quality.push("out_of_range_samples".to_string());
        }
        if open.bad_rows > 0 {
            quality.push("bad_rows".to_string());
        }
        if open.gps_lost {
            quality.push("gps_lost".to_string());
        }
        if open.gps_jumps > 0 {
            quality.push("gps_jumps".to_string());
        }
        let replaced = open.cleaner.as_ref().map(QaCleaner::replaced);
        let qa = match open.qa {
            Some(detector) => SegmentQa::new(
                detector.finish(),
                open.dropouts,
                open.samples,
                self.cfg.qa.mode,
            ),
            None => SegmentQa::off(),
        };
        let qa_failed = qa.checked() && qa.flagged_share > self.cfg.qa.max_flagged_share;
        if qa_failed {
            quality.push(QA_FAILED.to_string());
            self.qa_failed.push(index);
            tracing::warn!(
                segment = index,
                flagged_samples = qa.flagged_samples,
                "QA flagged {:.2} % of the segment's samples (more than max_flagged_share {}): \
                 qa_failed, left out of the labels and the design decision",
                100.0 * qa.flagged_share,
                self.cfg.qa.max_flagged_share
            );
        }
        if let Some(n) = replaced.filter(|_| qa.flagged_samples > 0) {
            tracing::warn!(
                segment = index,
                replaced_samples = n,
                flagged_samples = qa.flagged_samples,
                "--qa exclude: {n} flagged samples replaced by linear interpolation (the rest \
                 only flagged)"
            );
        }
        // The distance since the segment opened (a segment opened before the input's first
        // fix or speed counts from zero).
        let distance_m = self
            .position
            .distance_m()
            .map(|now| now - open.distance_start_m.unwrap_or(0.0));
        // A segment whose every sample was skipped (beyond the sensor range, or not finite)
        // has nothing to evaluate: flagged, no variants (not a_w 0, "not uncomfortable").
        let usable = open.samples - open.non_finite - open.out_of_range;
        let long_enough = duration_s >= self.cfg.min_segment_s;
        let not_evaluated_reason = if !long_enough {
            Some(NotEvaluated::TooShort)
        } else if usable == 0 {
            Some(NotEvaluated::NoUsableSamples)
        } else {
            None
        };
        let evaluated = not_evaluated_reason.is_none();
        if !long_enough {
            quality.push("too_short".to_string());
        }
        if not_evaluated_reason == Some(NotEvaluated::NoUsableSamples) {
            tracing::warn!(
                segment = index,
                samples = open.samples,
                out_of_range_samples = open.out_of_range,
                non_finite_samples = open.non_finite,
                "segment not evaluated: {}",
                NotEvaluated::NoUsableSamples.text()
            );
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
        let mut accel_levels = None;
        if evaluated {
            let results = self.sweep.segment(self.cfg.residue);
            accel_levels = self.sweep.accel_time_at_level().map(|samples| AccelLevels {
                width_mps2: self.cfg.spectra.accel_bin_width_mps2,
                samples,
            });
            for ((variant, params), r) in self.grid.iter().zip(self.sweep.params()).zip(results) {
                let natural_frequency_hz = params.natural_frequency_hz();
                let mut fat = r.fatigue;
                let (damage_per_km, km_to_failure) = per_km(fat.damage, distance_m);
                let spectra = fat.spectra.take().map(|cycles| {
                    Arc::new(VariantSpectra {
                        cycles: *cycles,
                        levels: r.levels,
                    })
                });
                let (del_n, del_n_per_km) =
                    self.del(spectra.as_deref().map(|s| s.cycles.del_sum), distance_m);
                let predicted = self
                    .model
                    .as_ref()
                    .map(|m| m.predict_aw(natural_frequency_hz, fat.blocks_to_failure));
                let extrapolated = self.model.as_ref().map(|m| {
                    m.extrapolation(natural_frequency_hz, fat.blocks_to_failure)
                        .any()
                });
                if extrapolated == Some(true) && !self.extrapolation_warned {
                    self.extrapolation_warned = true;
                    tracing::warn!(
                        segment = index,
                        stiffness_n_per_mm = params.stiffness_n_per_mm,
                        natural_frequency_hz,
                        blocks_to_failure = fat.blocks_to_failure,
                        "predicted a_w is an extrapolation: input outside the model's training \
                         range (this and later ones are marked `extrapolated: true`)"
                    );
                }
                variants.push(VariantReport {
                    variant,
                    stiffness_n_per_mm: params.stiffness_n_per_mm,
                    damping_ns_per_m: params.damping_ns_per_m,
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
                    static_sag_mm: design::static_sag_mm(
                        params.sprung_mass_kg,
                        params.stiffness_n_per_mm,
                    ),
                    deflection_min_mm: r.travel.deflection_min_m * 1e3,
                    deflection_max_mm: r.travel.deflection_max_m * 1e3,
                    deflection_rms_mm: r.travel.deflection_rms_m * 1e3,
                    bump_stop_contacts: r.travel.bump_stop_contacts,
                    cycles: fat.cycles,
                    damage: fat.damage,
                    blocks_to_failure: fat.blocks_to_failure,
                    damage_per_km,
                    km_to_failure,
                    del_n,
                    del_n_per_km,
                    spectra,
                    stress_range_histogram: fat.range_histogram,
                    predicted_aw_mps2: predicted,
                    predicted_minus_measured_mps2: predicted.map(|p| p - r.ride.aw_mps2),
                    extrapolated,
                });
            }
            if !qa_failed {
                self.add_to_label(&open.label, duration_s, distance_m, &variants);
            }
            self.add_to_drive_spectra(&variants, accel_levels.as_ref());
        }
        let psd = open.welch.psd();
        let plots = SegmentPlots {
            envelope: open.envelope.bins().to_vec(),
            track: open.track.points(),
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
            damage: open.damage,
            out_of_range_samples: open.out_of_range,
            bad_rows: open.bad_rows,
            section: open.section,
            lap: open.lap,
            distance_m,
            mean_speed_kmh: distance_m
                .filter(|_| duration_s > 0.0)
                .map(|d| d / duration_s * 3.6),
            gps_fix_fraction: self
                .position
                .has_fix()
                .then(|| (open.fix_covered_s / duration_s.max(f64::MIN_POSITIVE)).min(1.0)),
            gps_jumps: open.gps_jumps,
            evaluated,
            not_evaluated_reason,
            input,
            variants,
            qa,
            qa_replaced_samples: replaced,
            plots,
            accel_levels: accel_levels.map(Arc::new),
        })
    }

    fn add_to_label(
        &mut self,
        label: &str,
        duration_s: f64,
        distance_m: Option<f64>,
        variants: &[VariantReport],
    ) {
        let n = variants.len();
        let acc = match self.labels.iter().position(|l| l.label == label) {
            Some(i) => &mut self.labels[i],
            None => {
                self.labels.push(LabelAcc {
                    label: label.to_string(),
                    segments: 0,
                    duration_s: 0.0,
                    distance_m: Some(0.0),
                    aw2_t: vec![0.0; n],
                    damage: vec![0.0; n],
                    defl_min_mm: vec![f64::INFINITY; n],
                    defl_max_mm: vec![f64::NEG_INFINITY; n],
                    contacts: vec![0; n],
                    del_sum: vec![0.0; n],
                });
                self.labels.last_mut().expect("just pushed")
            }
        };
        acc.segments += 1;
        acc.duration_s += duration_s;
        acc.distance_m = add_distance(acc.distance_m, distance_m);
        for (i, v) in variants.iter().enumerate() {
            acc.aw2_t[i] += v.aw_mps2 * v.aw_mps2 * duration_s;
            acc.damage[i] += v.damage;
            acc.defl_min_mm[i] = acc.defl_min_mm[i].min(v.deflection_min_mm);
            acc.defl_max_mm[i] = acc.defl_max_mm[i].max(v.deflection_max_mm);
            acc.contacts[i] += v.bump_stop_contacts;
            acc.del_sum[i] += v.spectra.as_ref().map_or(f64::NAN, |s| s.cycles.del_sum);
        }
    }

    /// An evaluated segment's level spectra and acceleration time-at-level into the drive's
    /// (every evaluated segment, `qa_failed` or not, as the drive chain counts every sample).
    fn add_to_drive_spectra(&mut self, variants: &[VariantReport], accel: Option<&AccelLevels>) {
        if let (Some(d), Some(a)) = (self.drive_accel.as_mut(), accel) {
            d.samples.merge(&a.samples);
        }
        for (i, v) in variants.iter().enumerate() {
            let Some(l) = v.spectra.as_ref().and_then(|s| s.levels.as_ref()) else {
                continue;
            };
            match self.drive_levels.get_mut(i) {
                Some(Some(d)) => {
                    d.level_crossings.merge(&l.level_crossings);
                    d.time_at_level.samples.merge(&l.time_at_level.samples);
                }
                Some(d) => *d = Some(l.clone()),
                None => {}
            }
        }
    }

    /// `del_n` and `del_n_per_km` from `Σ n ΔF^m` (`None`: the spectra are off).
    fn del(&self, del_sum: Option<f64>, distance_m: Option<f64>) -> (Option<f64>, Option<f64>) {
        let Some(sum) = del_sum.filter(|s| !s.is_nan()) else {
            return (None, None);
        };
        let s = &self.cfg.spectra;
        let m = s.slope(&self.cfg.material);
        let del = crate::spectra::damage_equivalent_load(sum, m, s.del_cycles);
        let km = distance_m
            .filter(|d| *d >= MIN_DISTANCE_M)
            .map(|d| crate::spectra::damage_equivalent_load(sum / (d / 1000.0), m, s.del_cycles));
        (Some(del), km)
    }

    /// End of the drive: close the open segment and summarise (drive damage with the residue
    /// closed by the configured [`ResidueMode`]).
    pub fn finish(mut self) -> (Option<SegmentReport>, DriveSummary) {
        let last = self.close_segment();
        let summary = self.summary_with(self.cfg.residue);
        (last, summary)
    }

    /// The running values so far, read without changing any state (the continuous chains'
    /// counters are cloned, the segment's buffered samples are not flushed), so the results
    /// of a run with snapshots are those of one without. Cost: one clone of each variant's
    /// rainflow counter — meant for a few snapshots a second, not per sample.
    pub fn snapshot(&self) -> RunningSnapshot {
        let aw = self.open.as_ref().map(|_| self.sweep.running_aw_mps2());
        let variants = self
            .sweep
            .params()
            .iter()
            .zip(self.sweep.drive(self.cfg.residue))
            .zip(self.grid.iter())
            .enumerate()
            .map(|(i, ((p, f), variant))| RunningVariant {
                variant,
                stiffness_n_per_mm: p.stiffness_n_per_mm,
                natural_frequency_hz: p.natural_frequency_hz(),
                segment_aw_mps2: aw.as_ref().map(|a| a[i]),
                drive_cycles: f.cycles,
                drive_damage: f.damage,
                drive_blocks_to_failure: f.blocks_to_failure,
            })
            .collect();
        RunningSnapshot {
            samples: self.samples,
            segments_closed: self.next_index,
            segment: self.open.as_ref().map(|_| self.next_index),
            segment_label: self.open.as_ref().map(|o| o.label.clone()),
            segment_samples: self.open.as_ref().map_or(0, |o| o.samples),
            variants,
        }
    }

    /// The drive summary so far (the continuous chains are cloned, not consumed).
    pub fn summary_with(&self, residue: ResidueMode) -> DriveSummary {
        let open_input_m = self.position.distance_m();
        let distance_km = match (self.distance_done_m, open_input_m) {
            (None, None) => None,
            (a, b) => Some((a.unwrap_or(0.0) + b.unwrap_or(0.0)) / 1000.0),
        };
        let drive: Vec<DriveVariant> = self
            .sweep
            .params()
            .iter()
            .zip(self.sweep.drive(residue))
            .zip(self.grid.iter())
            .map(|((p, f), variant)| {
                let spectra = f.spectra.map(|cycles| {
                    Arc::new(VariantSpectra {
                        cycles: *cycles,
                        levels: self.drive_levels[variant.index].clone(),
                    })
                });
                let (del_n, del_n_per_km) = self.del(
                    spectra.as_ref().map(|s| s.cycles.del_sum),
                    distance_km.map(|d| d * 1000.0),
                );
                DriveVariant {
                    variant,
                    stiffness_n_per_mm: p.stiffness_n_per_mm,
                    damping_ns_per_m: p.damping_ns_per_m,
                    natural_frequency_hz: p.natural_frequency_hz(),
                    cycles: f.cycles,
                    damage: f.damage,
                    blocks_to_failure: f.blocks_to_failure,
                    del_n,
                    del_n_per_km,
                    spectra,
                }
            })
            .collect();
        let labels: Vec<LabelSummary> = self
            .labels
            .iter()
            .map(|acc| LabelSummary {
                label: acc.label.clone(),
                segments: acc.segments,
                duration_s: acc.duration_s,
                distance_km: acc.distance_m.map(|d| d / 1000.0),
                variants: self
                    .sweep
                    .params()
                    .iter()
                    .zip(self.grid.iter())
                    .map(|(p, variant)| {
                        let i = variant.index;
                        let (damage_per_km, km_to_failure) = per_km(acc.damage[i], acc.distance_m);
                        let (del_n, del_n_per_km) = self.del(Some(acc.del_sum[i]), acc.distance_m);
                        LabelVariant {
                            variant,
                            stiffness_n_per_mm: p.stiffness_n_per_mm,
                            damping_ns_per_m: p.damping_ns_per_m,
                            natural_frequency_hz: p.natural_frequency_hz(),
                            aw_mps2: (acc.aw2_t[i] / acc.duration_s).sqrt(),
                            damage: acc.damage[i],
                            blocks_to_failure: blocks(acc.damage[i]),
                            deflection_min_mm: acc.defl_min_mm[i],
                            deflection_max_mm: acc.defl_max_mm[i],
                            bump_stop_contacts: acc.contacts[i],
                            damage_per_km,
                            km_to_failure,
                            del_n,
                            del_n_per_km,
                        }
                    })
                    .collect(),
            })
            .collect();
        let target = LifeTarget {
            blocks: self.cfg.life_target_blocks,
            km: self.cfg.life_target_km,
        };
        let design = (target.blocks.is_some() || target.km.is_some()).then(|| {
            let mut d = design_decision(
                target,
                self.cfg.travel_limit_mm,
                self.sweep.params(),
                &labels,
            );
            d.left_out_segments = self.qa_failed.clone();
            d
        });
        DriveSummary {
            samples: self.samples,
            segments: self.next_index,
            distance_km,
            labels,
            warnings: self.warnings.clone(),
            design,
            input_damage: self.input_damage.clone(),
            bad_rows: self.bad_rows,
            qa_failed_segments: self.qa_failed.clone(),
            spectra: self.drive_accel.as_ref().map(|accel| {
                let s = &self.cfg.spectra;
                let vs: Vec<_> = drive
                    .iter()
                    .filter_map(|d| {
                        let sp = d.spectra.as_deref()?;
                        Some((d.stiffness_n_per_mm, d.damping_ns_per_m, sp))
                    })
                    .collect();
                spectra::summary(
                    s,
                    s.slope(&self.cfg.material),
                    1.0 / self.sample_rate_hz,
                    &vs,
                    accel,
                )
            }),
            drive,
        }
    }
}

/// A sample's data time on the fixes' clock, ns: a file with no clock of its own (CSV: host
/// time 0) is timed from [`crate::event::DEFAULT_START_NS`], as its fixes are.
#[inline(always)]
fn data_time_ns(s: &Sample) -> i64 {
    if s.host_time_ns > 0 {
        s.host_time_ns
    } else {
        crate::event::DEFAULT_START_NS + (s.time_s() * 1e9).round() as i64
    }
}

/// `--qa exclude`: a sample let out of the [`QaCleaner`] goes where a segment's sample goes
/// in [`Evaluator::feed_sample`].
#[inline]
fn feed_clean(
    stats: &mut SignalStats,
    welch: &mut Welch,
    envelope: &mut Envelope,
    sweep: &mut Sweep,
    tape: &mut Option<Vec<f64>>,
    y: f64,
    t_s: f64,
) {
    stats.push(y);
    welch.push(y);
    envelope.push(t_s, y);
    sweep.push(y, true);
    if let Some(tape) = tape.as_mut() {
        tape.push(y);
    }
}

/// A segment's words for input damage (with byte offsets) and the quality flag it sets.
fn damage_text(kind: &DiagnosticKind) -> Option<(String, &'static str)> {
    match kind {
        DiagnosticKind::Truncated { valid_end, .. } => {
            Some((format!("truncated at byte {valid_end}"), "truncated"))
        }
        DiagnosticKind::NotClosed => Some((
            "not closed (the recorder was killed or the power cut): up to a flush interval \
             missing at the end"
                .to_string(),
            "not_closed",
        )),
        DiagnosticKind::CorruptChunk {
            offset,
            start_ns,
            end_ns,
        } => Some((
            format!(
                "corrupt chunk at byte {offset} skipped: log time {start_ns}..={end_ns} ns lost"
            ),
            "corrupt_chunk",
        )),
        _ => None,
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

/// The design decision ([`crate::evaluate::design`]) over the label table: life on every
/// label; travel within `travel_limit_mm` — static sag plus the largest dynamic compression of
/// any label (`Candidate::max_compression_mm`, the labels' `deflection_max_mm`), and no
/// bump-stop contact on any label (`bump_stop_contacts`, summed over the labels); then the
/// lowest mean a_w. Without labels (nothing evaluated) only the static sag is checked.
pub fn design_decision(
    target: LifeTarget,
    travel_limit_mm: f64,
    params: &[QuarterCarParams],
    labels: &[LabelSummary],
) -> design::Decision {
    let names: Vec<String> = labels.iter().map(|l| l.label.clone()).collect();
    let candidates: Vec<Candidate> = params
        .iter()
        .enumerate()
        .map(|(i, p)| Candidate {
            stiffness_n_per_mm: p.stiffness_n_per_mm,
            damping_ns_per_m: p.damping_ns_per_m,
            sprung_mass_kg: p.sprung_mass_kg,
            aw_mps2: labels.iter().map(|l| l.variants[i].aw_mps2).collect(),
            blocks_to_failure: labels
                .iter()
                .map(|l| l.variants[i].blocks_to_failure)
                .collect(),
            km_to_failure: labels.iter().map(|l| l.variants[i].km_to_failure).collect(),
            max_compression_mm: labels
                .iter()
                .map(|l| l.variants[i].deflection_max_mm)
                .reduce(f64::max),
            bump_stop_contacts: labels
                .iter()
                .map(|l| l.variants[i].bump_stop_contacts)
                .reduce(|a, b| a + b),
        })
        .collect();
    decide(&names, &candidates, target, travel_limit_mm)
}
