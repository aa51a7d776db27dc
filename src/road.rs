//! Synthetic road: ISO 8608 random profile plus half-sine speed bumps.
