//! Guidance laws behind one trait: each maps the current relative state to a command. Guidance
//! depends only on the setup and the latest state (and, for the optimal law, a warm start that
//! only speeds it up), so a session can move between servers without losing anything.

mod laws;
pub mod proportional_navigation;
pub mod session;
pub mod timing;

pub use laws::{OptimalFeedback, SptClosedLoop, SptOpenLoop};
pub use proportional_navigation::ProportionalNavigation;

use crate::frames::RelativeState;
use crate::problem::Params;

/// Heading error below which the vehicle counts as on course (about 0.57 degrees).
pub const ON_COURSE_HEADING_ERROR_RAD: f64 = 0.01;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Phase {
    Aligning,
    OnCourse,
    Captured,
    NoIntercept,
    /// Wings level on the present heading (`c = 0`): the telemetry was too old to act on, or
    /// the stream fell silent. The command's detail says which.
    Hold,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Command {
    /// `c`, the control of eq 10.
    pub control: f64,
    pub turn_rate_radps: f64,
    /// Relative frame; the edge maps it to the world.
    pub commanded_heading_rad: f64,
    /// `v_u * turn rate`: what the inner loop must generate.
    pub normal_accel_mps2: f64,
    /// Predicted time to capture; 0 when there is none (no intercept): never infinite.
    pub time_to_go_s: f64,
    pub range_m: f64,
    pub phase: Phase,
    pub detail: Option<String>,
}

impl Command {
    pub fn new(
        p: &Params,
        s: &RelativeState,
        control: f64,
        heading_rad: f64,
        time_to_go_s: f64,
        phase: Phase,
    ) -> Self {
        let turn_rate_radps = p.turn_rate_gain_radps() * control;
        Self {
            control,
            turn_rate_radps,
            commanded_heading_rad: heading_rad,
            normal_accel_mps2: p.uav_speed_mps * turn_rate_radps,
            time_to_go_s: if time_to_go_s.is_finite() {
                time_to_go_s
            } else {
                0.0
            },
            range_m: s.range_m(),
            phase,
            detail: None,
        }
    }

    pub fn captured(p: &Params, s: &RelativeState) -> Self {
        Self::new(p, s, 0.0, s.heading_rad, 0.0, Phase::Captured)
    }
}

pub trait GuidanceLaw: Send {
    /// The command at time `t_s` (seconds since the law started) from the state `s`.
    fn command(&mut self, t_s: f64, s: &RelativeState) -> Command;

    /// Takes new parameters (the vehicles' speeds change a little from one telemetry message to
    /// the next); false when the law cannot, and must be built anew.
    fn retune(&mut self, _p: Params) -> bool {
        false
    }

    /// The relative frame turned by `course_change_rad` since the last command (the carrier's
    /// course, estimated, wanders; at rest it is noise): a law that carries angles of the old
    /// frame turns them into the new one. Relative angles fall by the change.
    fn reframe(&mut self, _course_change_rad: f64) {}

    /// Whether the next command will search every extremal (an exact solve, milliseconds) rather
    /// than follow or evaluate a law in closed form (microseconds). The service queues the two
    /// apart.
    fn next_step_searches(&self) -> bool {
        false
    }
}

/// The phase from a heading error, once capture and feasibility are settled.
pub fn phase_of(heading_error_rad: f64) -> Phase {
    if heading_error_rad.abs() > ON_COURSE_HEADING_ERROR_RAD {
        Phase::Aligning
    } else {
        Phase::OnCourse
    }
}

/// Which law a session runs (also the command line's `--law`, in kebab case).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
pub enum LawKind {
    SptOpenLoop,
    SptClosedLoop,
    OptimalFeedback,
    /// The classical baseline (`proportional_navigation`).
    ProportionalNavigation,
}

/// Builds a law; the open loop is fixed by the state it starts from. `navigation_constant` is
/// proportional navigation's `N` (the other laws have none).
pub fn make_law(
    kind: LawKind,
    p: Params,
    capture_radius_m: f64,
    navigation_constant: f64,
    s0: &RelativeState,
) -> Box<dyn GuidanceLaw> {
    match kind {
        LawKind::SptOpenLoop => Box::new(SptOpenLoop::new(p, capture_radius_m, s0)),
        LawKind::SptClosedLoop => Box::new(SptClosedLoop {
            params: p,
            capture_radius_m,
        }),
        LawKind::OptimalFeedback => Box::new(OptimalFeedback::new(p, capture_radius_m)),
        LawKind::ProportionalNavigation => Box::new(ProportionalNavigation {
            params: p,
            capture_radius_m,
            navigation_constant,
        }),
    }
}
