//! Dynamics: integrators, the relative kinematic model, the point-mass model and its autopilot,
//! and the guidance loop that flies a law.

pub mod closed_loop;
pub mod integrators;
pub mod kinematic;
pub mod point_mass;
pub mod scenario;
