//! Velocity layer (adaptive observer, PID baseline) and attitude layer (planner, geometric controller) (pure library).
