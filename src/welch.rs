//! Streaming Welch power spectral density (Hann window, 50 % overlap).
