//! Streaming rainflow cycle counting per ASTM E1049-85.
