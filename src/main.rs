//! The `drivesweep` command: parse the arguments, run, map the result to an
//! exit status. Everything else lives in the library.

use std::process::ExitCode;

fn main() -> ExitCode {
    keep_freed_memory();
    drivesweep::cli::main()
}

/// Let glibc's malloc serve large blocks from its heaps and keep what is
/// freed, instead of mapping each block of 128 KiB or more afresh and
/// unmapping it when freed. A sweep allocates and frees such blocks for
/// every part (its frame, the encoder's and zstd's buffers), and each new
/// mapping costs a page fault and a cleared page per 4 KiB: a tenth of
/// what comes after the compute of a 1000-run sweep. The heaps then hold
/// at most a part's worth of freed memory, some tens of MiB.
///
/// And start each thread's heap (glibc gives threads arenas of their
/// own) with room for 16 MiB. A heap otherwise grows by what each request
/// needs, an `mprotect` at a time: some 240 in a W1 sweep, each taking
/// the process's memory map for writing, which holds up the page faults
/// of every other thread (`perf` on `sched_switch`: 1.7 ms of a W1
/// process's threads blocked so). Room not used costs nothing: a page is
/// only backed once it is touched.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        const MIB: libc::c_int = 1 << 20;
        // SAFETY: mallopt only sets allocator parameters; it is called
        // before any other thread exists.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 64 * MIB);
            libc::mallopt(libc::M_TRIM_THRESHOLD, 256 * MIB);
            libc::mallopt(libc::M_TOP_PAD, 16 * MIB);
        }
    }
}
