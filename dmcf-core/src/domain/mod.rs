//! Domain-decomposed rollouts: a scene split into slabs of space, one per process, each process
//! stepping the particles of its slab (docs/training.md, *Several machines*).
//!
//! Each step, every process sends each other process the particles it needs (one all-to-all):
//! those within the halo of its slab, where the halo is the network's receptive field
//! ([`crate::network::NetworkConfig::receptive_field`]) plus twice the largest distance a
//! particle moves in the predictor, so that every point an owned row reads is there. Particles
//! that crossed into another slab move to its process in the same exchange. The hierarchical
//! network's whole-scene quantities (mean velocity, fluid box, level-0 centroid) are summed over
//! the processes ([`crate::network::frame`]). Every owned row is then computed as in one
//! process, up to the order of float sums; the ASCC's pairs that straddle a cut are computed on
//! both sides from the same inputs, so the total momentum changes by round-off only.
//!
//! The transport is [`Exchange`]: MPI in the `dmcf` binary (feature `mpi`), threads of one
//! process in [`local::LocalGroup`] (tests, and a check on one machine).

pub mod local;
pub mod rollout;
pub mod slabs;

pub use crate::network::frame::Reduce;
pub use local::LocalGroup;
pub use rollout::{rollout_part, DomainError, Part, PartStats};
pub use slabs::Slabs;

/// The processes of a decomposed scene, this one of them.
pub trait Exchange: Reduce {
    /// This process, from 0.
    fn rank(&self) -> usize;
    /// Processes in the group.
    fn size(&self) -> usize;
    /// Sends `send[k]` to process k (one entry per process; this one's own is not sent) and
    /// returns what each process sent to this one, in rank order (this one's entry empty).
    fn all_to_all(&self, send: &[Vec<f64>]) -> Vec<Vec<f64>>;
}
