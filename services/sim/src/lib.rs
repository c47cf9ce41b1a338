//! World model: Follower dynamics, Carrier trajectories, deck, wind, camera measurement model (pure library).
