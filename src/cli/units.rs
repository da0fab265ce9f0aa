//! Length units at the command line: metres or feet (the paper's unit). Angles stay in radians,
//! times in seconds; speeds follow the length unit (per second).

use clap::ValueEnum;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, serde::Serialize)]
pub enum Units {
    M,
    Ft,
}

pub use crate::examples::METRES_PER_FOOT;

impl Units {
    /// Metres per unit.
    pub fn scale(self) -> f64 {
        match self {
            Units::M => 1.0,
            Units::Ft => METRES_PER_FOOT,
        }
    }

    pub fn to_m(self, x: f64) -> f64 {
        x * self.scale()
    }

    pub fn in_units(self, x_m: f64) -> f64 {
        x_m / self.scale()
    }

    pub fn label(self) -> &'static str {
        match self {
            Units::M => "m",
            Units::Ft => "ft",
        }
    }
}
