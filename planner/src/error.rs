//! What can stop the planner before or after its solve (a solve itself always ends with an
//! [`crate::solver::sqp::SqpStatus`] and its best iterate).

use gaitlab_sim::hybrid::Termination;
use gaitlab_sim::topology::Domain;

/// Why a seed or a warm start could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    /// The gait to resample was walked for one step by the simulator and did not complete it.
    #[error("the gait does not walk one step ({termination} after {rows} trace rows)")]
    DoesNotWalk {
        termination: Termination,
        /// Trace rows recorded before the walk ended.
        rows: usize,
    },
    /// The walk completed without a sample in this domain (a zero-length domain).
    #[error("the gait does not walk one step (no trace rows in {0})")]
    NoTraceRows(Domain),
}
