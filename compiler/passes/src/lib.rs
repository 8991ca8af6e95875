//! Canonicalization passes (in progress).
