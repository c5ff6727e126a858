//! # dmcf-data
//!
//! Datasets for dmcf-rs without Burn: the original `*.msgpack.zst` format ([`format`], [`io`]),
//! and (to come) the reference SPH solver, scene generators and metrics.

pub mod emd;
pub mod error;
pub mod format;
pub mod io;
pub mod metrics;
pub mod sph;
pub mod summary;
pub mod compare;

pub use error::DataError;
pub use format::{Boundary, Frame, Vec3};
pub use io::{read_frames, write_frames};
