//! process (next)
