"""remora vision."""
