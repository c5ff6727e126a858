//! An [`Exchange`] between threads of one process: each thread is one "rank" of a decomposed
//! scene. It exchanges through shared memory what MPI sends over the network, so a
//! decomposition can be checked against the one-process rollout without MPI.

use std::sync::{Arc, Barrier, Mutex};

use super::{Exchange, Reduce};

struct Shared {
    barrier: Barrier,
    slots: Mutex<Vec<Vec<f64>>>,
}

/// One rank of a group of threads; make the group with [`LocalGroup::new`] and move one member
/// into each thread. Every member must take part in every collective, in the same order.
pub struct LocalGroup {
    shared: Arc<Shared>,
    rank: usize,
    size: usize,
}

impl LocalGroup {
    /// The `size` members of a new group, rank 0 first.
    pub fn new(size: usize) -> Vec<LocalGroup> {
        let size = size.max(1);
        let shared = Arc::new(Shared { barrier: Barrier::new(size), slots: Mutex::new(vec![Vec::new(); size]) });
        (0..size).map(|rank| LocalGroup { shared: shared.clone(), rank, size }).collect()
    }

    fn gather(&self, rows: &[f64]) -> Vec<Vec<f64>> {
        self.shared.slots.lock().unwrap_or_else(|e| e.into_inner())[self.rank] = rows.to_vec();
        self.shared.barrier.wait();
        let all = self.shared.slots.lock().unwrap_or_else(|e| e.into_inner()).clone();
        // Nobody writes the next collective's rows before everyone has read these.
        self.shared.barrier.wait();
        all
    }

    fn combine(&self, buf: &mut [f64], op: impl Fn(f64, f64) -> f64) {
        let all = self.gather(buf);
        // In rank order on every member, so all get the same bits.
        for (k, b) in buf.iter_mut().enumerate() {
            *b = all.iter().map(|r| r[k]).reduce(&op).expect("a group has a member");
        }
    }
}

impl Reduce for LocalGroup {
    fn sum(&self, buf: &mut [f64]) {
        self.combine(buf, |a, b| a + b);
    }

    fn min(&self, buf: &mut [f64]) {
        self.combine(buf, f64::min);
    }
}

impl Exchange for LocalGroup {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn all_to_all(&self, send: &[Vec<f64>]) -> Vec<Vec<f64>> {
        assert_eq!(send.len(), self.size, "one send buffer per member");
        // Posted as [lengths…, rows for member 0, rows for member 1, …].
        let mut post: Vec<f64> = send.iter().map(|v| v.len() as f64).collect();
        for (k, v) in send.iter().enumerate() {
            if k != self.rank {
                post.extend(v);
            }
        }
        let all = self.gather(&post);
        all.iter()
            .enumerate()
            .map(|(k, p)| {
                if k == self.rank {
                    return Vec::new();
                }
                let lens: Vec<usize> = p[..self.size].iter().map(|&l| l as usize).collect();
                let at: usize = (0..self.rank).filter(|&m| m != k).map(|m| lens[m]).sum();
                p[self.size + at..][..lens[self.rank]].to_vec()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn members_sum_take_minima_and_exchange_rows() {
        let members = LocalGroup::new(3);
        let out: Vec<_> = std::thread::scope(|s| {
            let hs: Vec<_> = members
                .into_iter()
                .map(|m| {
                    s.spawn(move || {
                        let r = m.rank() as f64;
                        let mut a = [r, 1.0];
                        m.sum(&mut a);
                        let mut b = [r, -r];
                        m.min(&mut b);
                        // Member r sends [r, k] to member k.
                        let send: Vec<Vec<f64>> = (0..3).map(|k| vec![r, k as f64]).collect();
                        let g = m.all_to_all(&send);
                        (m.rank(), a, b, g)
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (rank, a, b, g) in out {
            assert_eq!(a, [3.0, 3.0]);
            assert_eq!(b, [0.0, -2.0]);
            let want: Vec<Vec<f64>> =
                (0..3).map(|k| if k == rank { vec![] } else { vec![k as f64, rank as f64] }).collect();
            assert_eq!(g, want, "member {rank}");
        }
    }
}
