//! Synthetic road source: seeded ISO 8608 road through a 2-DOF quarter car.
