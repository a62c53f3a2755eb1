//! The threads a lockstep run shares its robots' work out to.
//!
//! Each call hands every thread one contiguous share of the robots, and a robot's work
//! reads only what the tick before it left, so the results are the same for any thread
//! count. The threads are made once for the run and kept: spawning them on every call,
//! twice a tick, cost more than they saved at 100 robots. The calling thread works the
//! first share itself: when it waited instead, the pool's threads, idle between calls,
//! spun beside it on the two cores while it did the tick's serial part.

/// A share smaller than this many robots is not worth a thread.
const SMALLEST_SHARE: usize = 32;

/// This thread alone, or this thread with a pool kept for the whole run.
pub enum Workers {
    /// Everything runs on the calling thread.
    Here,
    /// The calling thread and a pool of threads beside it.
    Pool(rayon::ThreadPool),
}

impl Workers {
    /// Up to `threads` threads, this one included, for a fleet of `robots` (this
    /// thread alone when that is 1, or when a share would be small).
    pub fn new(threads: usize, robots: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        let threads = threads.min(robots / SMALLEST_SHARE).max(1);
        if threads == 1 {
            return Ok(Self::Here);
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads - 1)
            .thread_name(|k| format!("lockstep-{}", k + 1))
            .build()
            .map(Self::Pool)
    }

    /// Runs `work(i, a[i], b[i])` for every `i`, each thread on its contiguous share.
    pub fn for_each<A: Send, B: Send>(&self, a: &mut [A], b: &mut [B], work: impl Fn(usize, &mut A, &mut B) + Sync) {
        let run = |from: usize, a: &mut [A], b: &mut [B]| {
            for (i, (x, y)) in a.iter_mut().zip(b.iter_mut()).enumerate() {
                work(from + i, x, y);
            }
        };
        match self {
            Self::Here => run(0, a, b),
            Self::Pool(pool) => {
                let share = a.len().div_ceil(pool.current_num_threads() + 1).max(1);
                pool.in_place_scope(|scope| {
                    let mut shares = a.chunks_mut(share).zip(b.chunks_mut(share)).enumerate();
                    let first = shares.next();
                    for (k, (a, b)) in shares {
                        let run = &run;
                        scope.spawn(move |_| run(k * share, a, b));
                    }
                    if let Some((_, (a, b))) = first {
                        run(0, a, b);
                    }
                });
            }
        }
    }

    /// Runs `work(i, a[i])` for every `i`, each thread on its contiguous share.
    pub fn for_each_one<A: Send>(&self, a: &mut [A], work: impl Fn(usize, &mut A) + Sync) {
        let mut nothing = vec![(); a.len()];
        self.for_each(a, &mut nothing, |i, x, _| work(i, x));
    }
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
