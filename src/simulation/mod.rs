//! Closed-loop simulation: a guidance law flown in the dynamics, in the relative frame (the
//! guidance loop) and in the world frame (scenarios with either model).

pub mod closed_loop;
pub mod monte_carlo;
pub mod scenario;
