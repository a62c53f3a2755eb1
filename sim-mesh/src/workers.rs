//! The threads a lockstep run shares its robots' work out to.
//!
//! Each call hands every thread one contiguous share of the robots, and a robot's work
//! reads only what the tick before it left, so the results are the same for any thread
//! count. The threads are made once for the run and kept: spawning them on every call,
//! twice a tick, cost more than they saved at 100 robots.

use rayon::prelude::*;

/// A share smaller than this many robots is not worth a thread.
const SMALLEST_SHARE: usize = 32;

/// This thread alone, or a pool kept for the whole run.
pub enum Workers {
    /// Everything runs on the calling thread.
    Here,
    /// A pool of threads; the calling thread waits while they work.
    Pool(rayon::ThreadPool),
}

impl Workers {
    /// Up to `threads` threads for a fleet of `robots` (this thread alone when that
    /// is 1, or when a share would be small).
    pub fn new(threads: usize, robots: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        let threads = threads.min(robots / SMALLEST_SHARE).max(1);
        if threads == 1 {
            return Ok(Self::Here);
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|k| format!("lockstep-{k}"))
            .build()
            .map(Self::Pool)
    }

    /// Runs `work(i, a[i], b[i])` for every `i`, each thread on its contiguous share.
    pub fn for_each<A: Send, B: Send>(&self, a: &mut [A], b: &mut [B], work: impl Fn(usize, &mut A, &mut B) + Sync) {
        match self {
            Self::Here => {
                for (i, (x, y)) in a.iter_mut().zip(b.iter_mut()).enumerate() {
                    work(i, x, y);
                }
            }
            Self::Pool(pool) => {
                let share = share(a.len(), pool);
                pool.install(|| {
                    a.par_iter_mut()
                        .zip(b.par_iter_mut())
                        .enumerate()
                        .with_min_len(share)
                        .for_each(|(i, (x, y))| work(i, x, y));
                });
            }
        }
    }

    /// Runs `work(i, a[i])` for every `i`, each thread on its contiguous share.
    pub fn for_each_one<A: Send>(&self, a: &mut [A], work: impl Fn(usize, &mut A) + Sync) {
        match self {
            Self::Here => a.iter_mut().enumerate().for_each(|(i, x)| work(i, x)),
            Self::Pool(pool) => {
                let share = share(a.len(), pool);
                pool.install(|| {
                    a.par_iter_mut()
                        .enumerate()
                        .with_min_len(share)
                        .for_each(|(i, x)| work(i, x));
                });
            }
        }
    }
}

/// The robots of `n` a thread of `pool` takes: pieces no shorter than this are one per
/// thread at most.
fn share(n: usize, pool: &rayon::ThreadPool) -> usize {
    n.div_ceil(pool.current_num_threads()).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_robot_is_worked_once_with_its_own_index_whatever_the_threads() {
        for threads in [1, 2, 3, 8] {
            let workers = Workers::new(threads, 1000).unwrap();
            let mut a: Vec<usize> = vec![0; 1000];
            let mut b: Vec<u32> = vec![0; 1000];
            workers.for_each(&mut a, &mut b, |i, x, y| {
                *x += i + 1;
                *y += 1;
            });
            workers.for_each_one(&mut b, |i, y| *y += i as u32);
            assert!(a.iter().enumerate().all(|(i, x)| *x == i + 1), "threads {threads}");
            assert!(
                b.iter().enumerate().all(|(i, y)| *y == i as u32 + 1),
                "threads {threads}"
            );
        }
    }

    #[test]
    fn a_small_fleet_stays_on_this_thread() {
        assert!(matches!(Workers::new(2, 40).unwrap(), Workers::Here));
        assert!(matches!(Workers::new(2, 64).unwrap(), Workers::Pool(_)));
    }
}
