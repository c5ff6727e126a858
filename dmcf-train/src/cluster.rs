//! Processes that work on one job (MPI ranks, `mpirun -np R dmcf …`): who this one is, and the
//! two collectives the trainer and the generator need. Without the `mpi` feature, or under
//! `mpirun -np 1`, there is one process and nothing is exchanged.
//!
//! What goes over the wire: one sum of the flattened gradients (and a flag per parameter) per
//! optimiser step in training; one barrier at the end of a sharded generation; in a
//! domain-decomposed rollout, per step one all-to-all of the rows near the cuts and five small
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
    use mpi::datatype::{Partition, PartitionMut};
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

        fn all_to_all(&self, send: &[Vec<f64>]) -> Vec<Vec<f64>> {
            let world = SimpleCommunicator::world();
            let count = |n: usize| mpi::Count::try_from(n).expect("fewer than 2^31 values between two ranks");
            let me = super::Collective::rank(self);
            let send_counts: Vec<mpi::Count> =
                send.iter().enumerate().map(|(k, v)| if k == me { 0 } else { count(v.len()) }).collect();
            let mut recv_counts = vec![0 as mpi::Count; send.len()];
            world.all_to_all_into(&send_counts[..], &mut recv_counts[..]);
            let displs = |counts: &[mpi::Count]| -> Vec<mpi::Count> {
                counts
                    .iter()
                    .scan(0 as mpi::Count, |at, &c| {
                        let d = *at;
                        *at += c;
                        Some(d)
                    })
                    .collect()
            };
            let (send_displs, recv_displs) = (displs(&send_counts), displs(&recv_counts));
            let flat: Vec<f64> =
                send.iter().enumerate().filter(|&(k, _)| k != me).flat_map(|(_, v)| v.iter().copied()).collect();
            let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
            let mut all = vec![0.0f64; total];
            {
                let out = Partition::new(&flat[..], &send_counts[..], &send_displs[..]);
                let mut into = PartitionMut::new(&mut all[..], &recv_counts[..], &recv_displs[..]);
                world.all_to_all_varcount_into(&out, &mut into);
            }
            recv_counts.iter().zip(&recv_displs).map(|(&c, &d)| all[d as usize..(d + c) as usize].to_vec()).collect()
        }
    }
}
