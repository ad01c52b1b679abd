//! The one error type of the crate.

/// Why a geometric estimate could not be made. Every solver returns this instead of a guess.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeomError {
    /// Fewer inputs than the solver needs.
    #[error("too few points: need at least {needed}, got {got}")]
    TooFewPoints {
        /// Minimum the solver needs.
        needed: usize,
        /// What was given.
        got: usize,
    },
    /// The best model found has fewer inliers than required.
    #[error("too few inliers: need at least {needed}, got {got}")]
    TooFewInliers {
        /// Minimum accepted.
        needed: usize,
        /// Inliers of the best model.
        got: usize,
    },
    /// The configuration does not determine the model (e.g. collinear points, no parallax).
    #[error("degenerate configuration: {0}")]
    Degenerate(String),
    /// Two inputs that must pair up have different lengths.
    #[error("length mismatch: {left_name} has {left} entries but {right_name} has {right}")]
    LengthMismatch {
        /// First input.
        left_name: &'static str,
        /// Its length.
        left: usize,
        /// Second input.
        right_name: &'static str,
        /// Its length.
        right: usize,
    },
    /// An input value is NaN or infinite.
    #[error("non-finite value in {what} at index {index}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index of the offending entry.
        index: usize,
    },
    /// An option or camera parameter is out of range.
    #[error("invalid {name}: {message}")]
    Invalid {
        /// Option or parameter name.
        name: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// The rays of a track meet at too small an angle for a reliable depth.
    #[error("triangulation angle {max_angle_deg:.3} deg is below the minimum {min_angle_deg} deg")]
    SmallAngle {
        /// Largest angle between two inlier rays.
        max_angle_deg: f64,
        /// Required minimum.
        min_angle_deg: f64,
    },
    /// A point's depth is too uncertain for the pixel noise (relative standard deviation).
    #[error("relative depth uncertainty {depth_std:.4} at 1 px is above the maximum {max_depth_std}")]
    UncertainDepth {
        /// The point's relative depth standard deviation (worst inlier view).
        depth_std: f64,
        /// Allowed maximum.
        max_depth_std: f64,
    },
}

/// Result alias of the crate.
pub type Result<T, E = GeomError> = std::result::Result<T, E>;
