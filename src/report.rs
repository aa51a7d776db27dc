//! Reports: JSON Lines, CSV (paper Table 2 shape), HTML with SVG plots.
