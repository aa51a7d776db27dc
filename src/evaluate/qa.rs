//! A segment's load-data quality checks ([`crate::qa`]) as reported: the segment JSON's `qa`
//! object, with the dropouts (the segment's gap events) beside the detector's checks, the
//! flagged share that sets the quality flag `qa_failed`, and the line the console prints.
//! With `mode = "off"` nothing was checked and the object is only `{"mode": "off"}`.

use serde::{Serialize, Serializer};

use crate::event::QaFlag;
use crate::qa::{Check, ClipCheck, DriftCheck, NoiseCheck, OffsetCheck, QaChecks, QaMode};
use crate::qa::{RunCheck, SpikeCheck};

/// The quality flag of a segment whose QA flagged more than `max_flagged_share` of its
/// samples: left out of the labels and the design decision.
pub const QA_FAILED: &str = QaFlag::FAILED;

/// Dropouts: the segment's gap events (missing sequence numbers, reconnects).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct DropoutCheck {
    /// Gap events, and the time of the last sample before each.
    #[serde(flatten)]
    pub check: Check,
    /// Samples missing, from the gap events.
    pub missing_samples: u64,
}

/// The segment JSON's `qa` object: one entry per check, and the mode; with the mode `off`
/// only the mode (nothing was checked: [`SegmentQa::off`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
#[serde(remote = "Self")]
pub struct SegmentQa {
    pub spikes: SpikeCheck,
    pub flat: RunCheck,
    pub clipped: ClipCheck,
    pub dropouts: DropoutCheck,
    pub offset: OffsetCheck,
    pub drift: DriftCheck,
    pub noise: NoiseCheck,
    /// Spike + flat-run + clipped-run samples.
    pub flagged_samples: u64,
    /// `flagged_samples / samples` (0 without samples); above `max_flagged_share`: `qa_failed`.
    pub flagged_share: f64,
    /// `report`, `exclude` (then the segment's `qa_replaced_samples` says how many were
    /// interpolated) or `off`.
    pub mode: QaMode,
}

impl Serialize for SegmentQa {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Off {
            mode: QaMode,
        }
        if self.checked() {
            SegmentQa::serialize(self, s)
        } else {
            Off { mode: self.mode }.serialize(s)
        }
    }
}

impl SegmentQa {
    /// The `qa` of a segment evaluated with the checks off.
    pub fn off() -> Self {
        SegmentQa {
            mode: QaMode::Off,
            ..SegmentQa::default()
        }
    }

    /// Whether the checks ran (the mode is not `off`): the counts mean something.
    pub fn checked(&self) -> bool {
        self.mode != QaMode::Off
    }

    /// The report of `checks` and `dropouts` over a segment of `samples`.
    pub fn new(checks: QaChecks, dropouts: DropoutCheck, samples: u64, mode: QaMode) -> Self {
        let flagged_samples = checks.flagged_samples();
        SegmentQa {
            flagged_samples,
            flagged_share: if samples > 0 {
                flagged_samples as f64 / samples as f64
            } else {
                0.0
            },
            spikes: checks.spikes,
            flat: checks.flat,
            clipped: checks.clipped,
            dropouts,
            offset: checks.offset,
            drift: checks.drift,
            noise: checks.noise,
            mode,
        }
    }

    /// `(name, check)` of each entry, in the JSON's order.
    pub fn checks(&self) -> [(&'static str, &Check); 7] {
        [
            ("spikes", &self.spikes.check),
            ("flat", &self.flat.check),
            ("clipped", &self.clipped.runs.check),
            ("dropouts", &self.dropouts.check),
            ("offset", &self.offset.check),
            ("drift", &self.drift.check),
            ("noise", &self.noise.check),
        ]
    }

    /// The segment's QA as diagnostics (published on `/diagnostics` at the segment's end):
    /// one [`QaFlag`] per check that fired (its count, first times and measured value), then
    /// `qa_failed` when `failed` (the flagged samples and share); none for a clean segment.
    pub fn flags(&self, failed: bool) -> Vec<QaFlag> {
        let mut out: Vec<QaFlag> = self
            .checks()
            .into_iter()
            .filter(|(_, c)| c.count > 0)
            .map(|(name, c)| QaFlag {
                check: name.to_string(),
                count: c.count,
                times_s: c.times_s.clone(),
                value: match name {
                    "offset" => Some(self.offset.mean_mps2),
                    "drift" => Some(self.drift.slope_mps2_per_min),
                    "noise" => self.noise.rms_mps2,
                    _ => None,
                },
            })
            .collect();
        if failed {
            out.push(QaFlag {
                check: QaFlag::FAILED.to_string(),
                count: self.flagged_samples,
                times_s: Vec::new(),
                value: Some(self.flagged_share),
            });
        }
        out
    }

    /// Whether any check fired.
    pub fn any(&self) -> bool {
        self.checks().iter().any(|(_, c)| c.count > 0)
    }

    /// The fired checks in words (`3 spikes, 1 flat run (200 samples), offset 1.02 m/s²`), or
    /// `None` when none fired.
    pub fn text(&self) -> Option<String> {
        let mut parts = Vec::new();
        let n = |c: &Check| c.count;
        if n(&self.spikes.check) > 0 {
            parts.push(format!("{} spikes", n(&self.spikes.check)));
        }
        if n(&self.flat.check) > 0 {
            parts.push(format!(
                "{} flat runs ({} samples)",
                n(&self.flat.check),
                self.flat.samples
            ));
        }
        if n(&self.clipped.runs.check) > 0 {
            parts.push(format!(
                "{} clipped runs ({} samples at ≥ {:.1} m/s²)",
                n(&self.clipped.runs.check),
                self.clipped.runs.samples,
                self.clipped.level_mps2
            ));
        }
        if n(&self.dropouts.check) > 0 {
            parts.push(format!(
                "{} dropouts ({} samples missing)",
                n(&self.dropouts.check),
                self.dropouts.missing_samples
            ));
        }
        if n(&self.offset.check) > 0 {
            parts.push(format!("offset {:.3} m/s²", self.offset.mean_mps2));
        }
        if n(&self.drift.check) > 0 {
            parts.push(format!(
                "drift {:.3} m/s²/min",
                self.drift.slope_mps2_per_min
            ));
        }
        if n(&self.noise.check) > 0 {
            parts.push(format!(
                "noise floor {:.4} m/s²",
                self.noise.rms_mps2.unwrap_or(f64::NAN)
            ));
        }
        (!parts.is_empty()).then(|| {
            format!(
                "qa: {} — {:.2} % of the samples flagged",
                parts.join(", "),
                100.0 * self.flagged_share
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_name_each_fired_check_and_the_failure() {
        let clean = SegmentQa::default();
        assert!(clean.flags(false).is_empty());
        let mut qa = SegmentQa::default();
        qa.spikes.check.add(1.5);
        qa.spikes.check.add(2.5);
        qa.offset.check.add(0.0);
        qa.offset.mean_mps2 = 0.8;
        qa.flagged_samples = 2;
        qa.flagged_share = 0.02;
        let flags = qa.flags(true);
        let named: Vec<_> = flags
            .iter()
            .map(|f| (f.check.as_str(), f.count, f.value))
            .collect();
        assert_eq!(
            named,
            [
                ("spikes", 2, None),
                ("offset", 1, Some(0.8)),
                (QA_FAILED, 2, Some(0.02))
            ]
        );
        assert_eq!(flags[0].times_s, [1.5, 2.5]);
        assert!(flags[2].failed() && !flags[0].failed());
    }
}
