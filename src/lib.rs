//! intercept-planner: minimum-time intercept of a moving drone carrier by a constant-speed UAV.
//!
//! The domain core (frames, validation, feasibility, the SPT and exact planners, the simulator
//! and the guidance laws) knows nothing of gRPC; `service`, `client` and `cli` are its edges.

pub mod feasibility;
pub mod frames;
pub mod problem;
pub mod sim;
pub mod spt;
pub mod optimal;
pub mod planner;
pub mod guidance;
