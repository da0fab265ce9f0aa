//! Dynamics: the integrators, the relative kinematic model (eqs 8-11) and the point-mass model
//! (eqs 1-7) with its autopilot. They know nothing of the laws that fly them.

pub mod integrators;
pub mod kinematic;
pub mod point_mass;
