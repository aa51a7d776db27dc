//! ISO 2631-1:1997 frequency weightings and whole-body vibration measures.
