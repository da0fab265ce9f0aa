//! intercept-planner: minimum-time intercept of a moving drone carrier by a constant-speed UAV.
//!
//! The domain core (frames, validation, feasibility, the SPT and exact planners, the simulator
//! and the guidance laws) knows nothing of gRPC; `service`, `client` and `cli` are its edges.

// The core, in the order of its imports (each module uses only those above it):
pub mod dynamics;
pub mod estimation;
pub mod feasibility;
pub mod fleet;
pub mod frames;
pub mod guidance;
pub mod layer;
pub mod optimal;
pub mod planner;
pub mod problem;
pub mod risk;
pub mod simulation;
pub mod spt;
// Built-in scenarios and the test domain, for every layer's tests and the edges.
pub mod examples;
// The edges.
pub mod cli;
pub mod client;
pub mod service;
