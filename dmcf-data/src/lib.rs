//! # dmcf-data
//!
//! Datasets for dmcf-rs without Burn: the original `*.msgpack.zst` format ([`format`], [`io`]),
//! the reference DFSPH solver ([`sph`]), scene families ([`scenes`]) and dataset generation
//! ([`generate`]), and evaluation metrics ([`metrics`], [`emd`], [`compare`]).

pub mod compare;
pub mod emd;
pub mod error;
pub mod format;
pub mod generate;
pub mod io;
pub mod metrics;
pub mod parts;
pub mod progress;
pub mod scenes;
pub mod shard;
pub mod sph;
pub mod stability;
pub mod summary;
pub mod vtk;

pub use error::DataError;
pub use format::{Boundary, Frame, Point};
pub use io::{read_frames, write_frames};
