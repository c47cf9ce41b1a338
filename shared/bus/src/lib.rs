//! remora-bus
