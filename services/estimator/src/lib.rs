//! Carrier estimator: Kalman filter on ArUco measurements with latency-exact fusion (pure library).
