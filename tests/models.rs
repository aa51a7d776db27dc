//! The numbers: the quarter car, ISO 2631-1, rainflow, strain-life, fatigue, the network,
//! statistics, the synthetic road, the vectorised sweep and the design choice against closed forms,
//! standards' tables and brute forces; the evaluation of segments, grids and travel the same way.
//!
//! One test binary; each area is a module in tests/models/ (`cargo test --test models <area>::`),
//! named by `#[path]`: a tests/models/main.rs root would make proptest look for the areas'
//! regressions in tests/proptest-regressions/, not next to each area's file.

mod common;

#[path = "models/batch_path.rs"]
mod batch_path;
#[path = "models/design.rs"]
mod design;
#[path = "models/fatigue.rs"]
mod fatigue;
#[path = "models/grid.rs"]
mod grid;
#[path = "models/iso2631.rs"]
mod iso2631;
#[path = "models/network.rs"]
mod network;
#[path = "models/pipeline.rs"]
mod pipeline;
#[path = "models/qa.rs"]
mod qa;
#[path = "models/quarter_car.rs"]
mod quarter_car;
#[path = "models/rainflow.rs"]
mod rainflow;
#[path = "models/road.rs"]
mod road;
#[path = "models/route_segments.rs"]
mod route_segments;
#[path = "models/spectra.rs"]
mod spectra;
#[path = "models/stats.rs"]
mod stats;
#[path = "models/strain_life.rs"]
mod strain_life;
#[path = "models/sweep.rs"]
mod sweep;
#[path = "models/travel.rs"]
mod travel;
