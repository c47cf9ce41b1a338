//! The remora command line: lockstep Monte Carlo simulation, SITL, reports.
