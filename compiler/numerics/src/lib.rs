//! Numerics contract (in progress).
