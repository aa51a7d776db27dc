//! springride's pure, synchronous core — physics, signal processing, fatigue, ride comfort and
//! the ride–durability network. No tokio, CLI, logging or I/O: each model is a small type with a
//! `push` / `finish` streaming API, and conditions a caller may want to log (an overdamped car)
//! are returned as data.
//!
//! * [`quarter_car`] — 1-DOF base-excited and 2-DOF road-driven quarter cars, exact
//!   matrix-exponential discretisation.
//! * [`iso2631`] — ISO 2631-1 frequency weightings, a_w, VDV, MTVV, crest factor, band method.
//! * [`rainflow`] — ASTM E1049-85 rainflow counting, streaming.
//! * [`strain_life`] — Neuber + Ramberg–Osgood local stress-strain, SWT and other life curves.
//! * [`fatigue`] — spring force → stress → rainflow → Miner damage.
//! * [`damage_edit`] — time-correlated damage and damage editing (a shorter rig drive).
//! * [`stats`], [`welch`] — signal statistics and the Welch PSD.
//! * [`road`] — ISO 8608 synthetic roads through a 2-DOF car.
//! * [`network`] — the paper's 2-2-1 tansig network and Levenberg–Marquardt training.
//! * [`sweep`] — the chain for every variant of the damper × spring grid at once in SIMD
//!   [`lanes`].
//! * [`envelope`] — min/max plot envelopes.
//! * [`geo`] — WGS 84 distances, a local plane, polygons and corridors.
//! * [`route`] — a route of named sections, the GPS route tracker and the odometer.
//! * [`named`] — enums chosen by name in configs and on command lines.
//! * [`trigger`] — a level trigger with pre/post-time and holdoff on a streamed signal.

pub mod damage_edit;
pub mod envelope;
pub mod fatigue;
pub mod geo;
pub mod iso2631;
pub mod lanes;
pub mod named;
pub mod network;
pub mod qa;
pub mod quarter_car;
pub mod rainflow;
pub mod road;
pub mod route;
pub mod spectra;
pub mod stats;
pub mod strain_life;
pub mod sweep;
pub mod trigger;
pub mod welch;

pub use named::Named;
