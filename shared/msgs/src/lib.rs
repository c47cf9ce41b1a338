//! remora-msgs
