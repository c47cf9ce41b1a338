//! remora-mavlink
