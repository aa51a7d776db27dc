//! Evaluation: the segmenter, the per-segment [`Evaluator`] (input statistics, the stiffness
//! sweep, the drive summary), the reports and the route file (GeoJSON sections).
//!
//! Layer rule: imports only [`crate::event`] and the pure core (`springride-core`), never a
//! source, the recorder or the config.

pub mod analysis;
pub mod design;
pub mod detail;
pub mod evaluator;
pub mod plausibility;
pub mod position;
pub mod qa;
pub mod report;
pub mod route_file;
pub mod segment;
pub mod spectra;
pub mod trigger;

pub use self::analysis::AnalysisConfig;
pub use self::evaluator::{
    design_decision, DriveSummary, Evaluator, NotEvaluated, SegmentReport, VariantReport,
};
pub use self::segment::SegmentMode;
