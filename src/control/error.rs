//! Why the controller cannot be built or cannot tick.

use thiserror::Error;

use crate::kinematics::KinematicsError;
use crate::world::GeometryError;

/// Why the controller cannot be built or cannot tick.
#[derive(Debug, Error)]
pub enum ControlError {
    /// The posture has the wrong length or a non-finite entry.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// A distance query failed.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// A parameter that cannot be used.
    #[error("controller parameter `{key}`: {reason}")]
    BadParameter {
        /// The parameter, as a path into [`crate::Params`] (`avoidance.safety_distance`).
        key: &'static str,
        /// Why.
        reason: String,
    },
    /// The target or a commanded rate is NaN or infinite.
    #[error("the {0} is not finite")]
    NonFinite(&'static str),
}

impl ControlError {
    /// A [`ControlError::BadParameter`].
    pub(crate) fn bad(key: &'static str, reason: impl Into<String>) -> Self {
        ControlError::BadParameter {
            key,
            reason: reason.into(),
        }
    }
}
