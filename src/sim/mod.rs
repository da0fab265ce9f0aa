//! Dynamics: integrators, the relative kinematic model, the point-mass model and its autopilot.

pub mod integrators;
pub mod kinematic;
