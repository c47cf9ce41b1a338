//! Position layer: smooth saturations and the hybrid landing automaton (pure library).
