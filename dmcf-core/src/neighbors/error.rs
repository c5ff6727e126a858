//! What can go wrong in a neighbour search.

use thiserror::Error;

use super::points::Point;

/// Errors of the neighbour search.
#[derive(Debug, Error, PartialEq)]
pub enum NeighborError {
    /// A coordinate is NaN or infinite.
    #[error("{set} point {index} has a non-finite coordinate {value:?}")]
    NonFinite {
        /// `"data"` or `"query"`.
        set: &'static str,
        /// Row of the offending point.
        index: usize,
        /// The point.
        value: Point,
    },
    /// The radius is not a positive finite number.
    #[error("search radius must be positive and finite, got {0}")]
    BadRadius(f32),
    /// More data points than a `u32` index can address.
    #[error("too many data points for u32 indices: {0}")]
    TooManyPoints(usize),
    /// The k-d tree could not be built.
    #[error("k-d tree construction failed: {0}")]
    Tree(String),
}
