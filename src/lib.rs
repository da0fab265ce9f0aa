//! intercept-planner: minimum-time intercept of a moving drone carrier by a constant-speed UAV.
//!
//! The domain core (frames, validation, feasibility, the SPT and exact planners, the simulator
//! and the guidance laws) knows nothing of gRPC; `service`, `client` and `cli` are its edges.

pub mod cli;
pub mod client;
pub mod examples;
pub mod feasibility;
pub mod frames;
pub mod guidance;
pub mod optimal;
pub mod planner;
pub mod problem;
pub mod service;
pub mod sim;
pub mod spt;
