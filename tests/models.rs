//! The numbers: the quarter car, ISO 2631-1, rainflow, strain-life, fatigue, the network,
//! statistics, the synthetic road, the vectorised sweep and the design choice against closed forms,
//! standards' tables and brute forces; the evaluation of segments, grids and travel the same way.
//!
//! One test binary, one module per area in tests/models/ (`cargo test --test models <area>::`).

mod common;

mod design;
mod fatigue;
mod grid;
mod iso2631;
mod network;
mod pipeline;
mod quarter_car;
mod rainflow;
mod road;
mod stats;
mod strain_life;
mod sweep;
mod travel;
