//! Where the sweep's workers start: one on each CPU the process may use.
//!
//! A new thread is queued on the CPU that the scheduler's load figures
//! call idlest, and for threads made one after another by a thread that
//! has just been running, that is often the same CPU for all of them; the
//! other CPU takes a waiting one over only at its next balancing. On two
//! vCPUs (Linux 6.18, HZ 250), timestamps from a temporary build put the
//! second worker of a W1 sweep to work 0.3-0.5 ms after the first window
//! was handed out (medians of 20), and 0.1 ms with this placement. Under
//! `perf record -e 'sched:*'`, which slows the start, both workers were
//! seen queued on one CPU while the other idled for 2-4 ms.
//!
//! A thread inherits the affinity mask of the thread that creates it, so
//! a worker created while its creator's mask holds one CPU starts on that
//! CPU. Its first act is to widen its mask again to every CPU the process
//! had: the scheduler stays free to move it later, and whatever it starts
//! is not pinned. The creator's own mask is put back once the pool is
//! built. Placement is only done when there are exactly as many workers as
//! CPUs, where each CPU gets one and there is nothing to choose; with
//! fewer, more, or a mask that cannot be read or set, the pool is built as
//! rayon builds it.

use rayon::{ThreadPool, ThreadPoolBuildError, ThreadPoolBuilder};

/// A pool of `threads` threads, each started on a CPU of its own when the
/// process may use exactly `threads` CPUs.
#[cfg(target_os = "linux")]
pub(crate) fn build_spread(threads: usize) -> Result<ThreadPool, ThreadPoolBuildError> {
    let builder = ThreadPoolBuilder::new().num_threads(threads);
    let Some(all) = CpuMask::of_this_thread() else {
        return builder.build();
    };
    let cpus = all.cpus();
    if threads < 2 || cpus.len() != threads {
        return builder.build();
    }
    let pool = builder
        .spawn_handler(|thread| {
            // Where setting a mask fails, the thread starts where the
            // scheduler puts it, as it would without placement.
            CpuMask::single(cpus[thread.index()]).set_for_this_thread();
            let widen_to = all.clone();
            let mut spawn = std::thread::Builder::new();
            if let Some(name) = thread.name() {
                spawn = spawn.name(name.to_string());
            }
            if let Some(size) = thread.stack_size() {
                spawn = spawn.stack_size(size);
            }
            spawn.spawn(move || {
                widen_to.set_for_this_thread();
                thread.run()
            })?;
            Ok(())
        })
        .build();
    // Back to the mask the creator had, which holds every CPU it was
    // narrowed to, so the system accepts it as it accepted those.
    all.set_for_this_thread();
    pool
}

/// Elsewhere there is no affinity mask to narrow, and the pool is built as
/// rayon builds it.
#[cfg(not(target_os = "linux"))]
pub(crate) fn build_spread(threads: usize) -> Result<ThreadPool, ThreadPoolBuildError> {
    ThreadPoolBuilder::new().num_threads(threads).build()
}

/// A set of CPUs, as `sched_getaffinity` and `sched_setaffinity` take it.
#[cfg(target_os = "linux")]
#[derive(Clone)]
struct CpuMask {
    set: libc::cpu_set_t,
}

#[cfg(target_os = "linux")]
impl CpuMask {
    fn empty() -> Self {
        // SAFETY: cpu_set_t is a plain bit array; all zeroes is the empty set.
        Self {
            set: unsafe { std::mem::zeroed() },
        }
    }

    /// The calling thread's mask; None if it cannot be read (more CPUs
    /// than a cpu_set_t holds, or a sandbox that refuses the call).
    fn of_this_thread() -> Option<Self> {
        let mut mask = Self::empty();
        // SAFETY: the pointer and size describe `mask.set`, which the call
        // fills; 0 is the calling thread.
        let rc = unsafe {
            libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut mask.set)
        };
        (rc == 0).then_some(mask)
    }

    fn single(cpu: usize) -> Self {
        let mut mask = Self::empty();
        // SAFETY: `cpu` comes from `cpus`, below CPU_SETSIZE.
        unsafe { libc::CPU_SET(cpu, &mut mask.set) };
        mask
    }

    /// Make this the calling thread's mask; false if the system refused.
    fn set_for_this_thread(&self) -> bool {
        // SAFETY: the pointer and size describe `self.set`, which the call
        // only reads; 0 is the calling thread.
        let rc = unsafe {
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &self.set)
        };
        rc == 0
    }

    /// The CPUs in the set, in increasing order.
    fn cpus(&self) -> Vec<usize> {
        (0..libc::CPU_SETSIZE as usize)
            // SAFETY: `c` is below CPU_SETSIZE.
            .filter(|&c| unsafe { libc::CPU_ISSET(c, &self.set) })
            .collect()
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    fn current_cpu() -> usize {
        // SAFETY: no arguments; returns the CPU the caller runs on.
        unsafe { libc::sched_getcpu() as usize }
    }

    #[test]
    fn a_thread_made_under_a_one_cpu_mask_starts_on_that_cpu() {
        let all = CpuMask::of_this_thread().unwrap();
        for cpu in all.cpus() {
            let seen = std::thread::spawn(move || {
                assert!(CpuMask::single(cpu).set_for_this_thread());
                std::thread::spawn(|| (current_cpu(), CpuMask::of_this_thread().unwrap().cpus()))
                    .join()
                    .unwrap()
            })
            .join()
            .unwrap();
            assert_eq!(seen, (cpu, vec![cpu]));
        }
    }

    #[test]
    fn spread_workers_and_their_creator_end_with_the_whole_mask() {
        let all = CpuMask::of_this_thread().unwrap().cpus();
        // On a one-CPU machine this is the unplaced path, which must hold too.
        let threads = all.len();
        let (creator, workers) = std::thread::spawn(move || {
            let pool = build_spread(threads).unwrap();
            assert_eq!(pool.current_num_threads(), threads);
            let workers = pool.broadcast(|_| CpuMask::of_this_thread().unwrap().cpus());
            (CpuMask::of_this_thread().unwrap().cpus(), workers)
        })
        .join()
        .unwrap();
        assert_eq!(creator, all);
        assert_eq!(workers, vec![all.clone(); threads]);
    }

    #[test]
    fn other_thread_counts_are_built_as_asked() {
        let cpus = CpuMask::of_this_thread().unwrap().cpus().len();
        for threads in [1, cpus + 1] {
            let pool = build_spread(threads).unwrap();
            assert_eq!(pool.current_num_threads(), threads);
        }
    }
}
