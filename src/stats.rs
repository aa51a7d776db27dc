//! Streaming signal statistics: mean, RMS, kurtosis (paper Eq. 5), crest factor.
