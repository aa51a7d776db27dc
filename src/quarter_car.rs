//! Quarter-car models (paper Sec. 2): 1-DOF base excitation and 2-DOF road-driven.
