//! Processes that work on one job (MPI ranks, `mpirun -np R dmcf …`): who this one is, and the
//! two collectives the trainer and the generator need. Without the `mpi` feature, or under
//! `mpirun -np 1`, there is one process and nothing is exchanged.
//!
//! What goes over the wire: one sum of the flattened gradients (and a flag per parameter) per
//! optimiser step in training; one barrier at the end of a sharded generation; in a
//! domain-decomposed rollout, per step one all-gather of the rows near the cuts and five small
//! reductions ([`dmcf_core::domain`]).

/// A group of processes, this one of them.
pub trait Collective: Send + Sync {
    /// This process, from 0.
    fn rank(&self) -> usize;
    /// Processes in the group.
    fn size(&self) -> usize;
    /// Element-wise sum of `buf` over every process, in place (every process gets it).
    fn sum(&self, buf: &mut [f64]);
    /// Waits until every process has got here.
    fn barrier(&self);
    /// Ends every process of the job with `code` (a failure on one rank must not leave the
    /// others waiting in a collective).
    fn abort(&self, code: i32) -> !;
    /// The group as the transport of a domain-decomposed rollout; `None` where it has none.
    fn exchange(&self) -> Option<&dyn dmcf_core::domain::Exchange> {
        None
    }
}

/// The MPI group of the job, through rsmpi and the system's MPI (Open MPI on Debian).
#[cfg(feature = "mpi")]
pub mod mpi_world {
    use mpi::collective::SystemOperation;
    use mpi::datatype::PartitionMut;
    use mpi::environment::{Threading, Universe};
    use mpi::topology::{Communicator, SimpleCommunicator};
    use mpi::traits::*;

    /// `MPI_COMM_WORLD`. Holds no handle: each call takes the world communicator anew, so the
    /// value can be shared with the trainer's threads; only the main thread calls it (MPI is
    /// initialised `Funneled`).
    #[derive(Debug, Clone, Copy)]
    pub struct MpiWorld;

    /// Initialises MPI (once per process): the universe, which finalises MPI when dropped, and the
    /// world. `None` when MPI was initialised already.
    pub fn init() -> Option<(Universe, MpiWorld)> {
        let (universe, _) = mpi::initialize_with_threading(Threading::Funneled)?;
        Some((universe, MpiWorld))
    }

    impl super::Collective for MpiWorld {
        fn rank(&self) -> usize {
            SimpleCommunicator::world().rank() as usize
        }

        fn size(&self) -> usize {
            SimpleCommunicator::world().size() as usize
        }

        fn sum(&self, buf: &mut [f64]) {
            let send = buf.to_vec();
            SimpleCommunicator::world().all_reduce_into(&send[..], buf, SystemOperation::sum());
        }

        fn barrier(&self) {
            SimpleCommunicator::world().barrier();
        }

        fn abort(&self, code: i32) -> ! {
            SimpleCommunicator::world().abort(code)
        }

        fn exchange(&self) -> Option<&dyn dmcf_core::domain::Exchange> {
            Some(self)
        }
    }

    impl dmcf_core::domain::Reduce for MpiWorld {
        fn sum(&self, buf: &mut [f64]) {
            super::Collective::sum(self, buf);
        }

        fn min(&self, buf: &mut [f64]) {
            let send = buf.to_vec();
            SimpleCommunicator::world().all_reduce_into(&send[..], buf, SystemOperation::min());
        }
    }

    impl dmcf_core::domain::Exchange for MpiWorld {
        fn rank(&self) -> usize {
            super::Collective::rank(self)
        }

        fn size(&self) -> usize {
            super::Collective::size(self)
        }

        fn all_gather(&self, rows: &[f64]) -> Vec<Vec<f64>> {
            let world = SimpleCommunicator::world();
            let size = world.size() as usize;
            let mine = mpi::Count::try_from(rows.len()).expect("fewer than 2^31 values per rank");
            let mut counts = vec![0 as mpi::Count; size];
            world.all_gather_into(&mine, &mut counts[..]);
            let displs: Vec<mpi::Count> = counts
                .iter()
                .scan(0 as mpi::Count, |at, &c| {
                    let d = *at;
                    *at += c;
                    Some(d)
                })
                .collect();
            let total: usize = counts.iter().map(|&c| c as usize).sum();
            let mut all = vec![0.0f64; total];
            {
                let mut partition = PartitionMut::new(&mut all[..], &counts[..], &displs[..]);
                world.all_gather_varcount_into(rows, &mut partition);
            }
            counts.iter().zip(&displs).map(|(&c, &d)| all[d as usize..(d + c) as usize].to_vec()).collect()
        }
    }
}
