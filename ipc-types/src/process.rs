//! Process plumbing shared by the binaries: realtime set-up (SCHED_FIFO, mlockall, CPU
//! pinning, each falling back with a warning), absolute-deadline sleeping on CLOCK_MONOTONIC,
//! termination flags, and the common start of the process binaries (their command lines are
//! clap parsers of their own).

use std::sync::atomic::{AtomicBool, Ordering};

/// Monotonic time [ns] (CLOCK_MONOTONIC).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `t_ns` (no drift across periods).
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
    }
}

/// What realtime set-up was granted.
#[derive(Debug, Clone, Default)]
pub struct RealtimeReport {
    /// SCHED_FIFO was set.
    pub fifo: bool,
    /// mlockall succeeded.
    pub locked: bool,
    /// The CPU affinity was set.
    pub pinned: bool,
    /// One line per thing that was not permitted.
    pub warnings: Vec<String>,
}

/// Asks for SCHED_FIFO at `priority` (0: skip), mlockall, and pinning to `cpu` (negative: skip);
/// whatever is not permitted becomes a warning, never an error.
pub fn setup_realtime(priority: u32, lock_memory: bool, cpu: i32) -> RealtimeReport {
    let mut rep = RealtimeReport::default();
    if lock_memory {
        // SAFETY: plain syscall.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            rep.locked = true;
        } else {
            rep.warnings.push(format!(
                "mlockall not permitted ({}); running with pageable memory",
                std::io::Error::last_os_error()
            ));
        }
    }
    if cpu >= 0 {
        // SAFETY: cpu_set_t is plain data; CPU_SET writes inside it.
        let ok = unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            libc::CPU_SET(cpu as usize, &mut set);
            libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) == 0
        };
        if ok {
            rep.pinned = true;
        } else {
            rep.warnings.push(format!(
                "pinning to CPU {cpu} not permitted ({})",
                std::io::Error::last_os_error()
            ));
        }
    }
    if priority > 0 {
        let p = libc::sched_param {
            sched_priority: priority as i32,
        };
        // SAFETY: valid sched_param.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) } == 0 {
            rep.fifo = true;
        } else {
            rep.warnings.push(format!(
                "SCHED_FIFO priority {priority} not permitted ({}); running SCHED_OTHER",
                std::io::Error::last_os_error()
            ));
        }
    }
    rep
}

/// The calling thread's CPU affinity mask.
fn affinity_mask() -> Result<libc::cpu_set_t, String> {
    // SAFETY: cpu_set_t is plain data, sized for the call.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(format!(
                "sched_getaffinity: {}",
                std::io::Error::last_os_error()
            ));
        }
        Ok(set)
    }
}

/// Sets the calling thread's CPU affinity mask.
fn set_affinity_mask(set: &libc::cpu_set_t) -> Result<(), String> {
    // SAFETY: a valid cpu_set_t, sized for the call.
    if unsafe { libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), set) } != 0 {
        return Err(format!(
            "sched_setaffinity: {}",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// The CPUs in `set`.
fn cpus_of(set: &libc::cpu_set_t) -> Vec<usize> {
    let max = 8 * core::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: CPU_ISSET reads inside the set for c < its size in bits.
    (0..max)
        .filter(|&c| unsafe { libc::CPU_ISSET(c, set) })
        .collect()
}

/// Takes CPU `cpu` out of the calling thread's affinity mask, so that a controller pinned there
/// has it to itself. Threads and processes started afterwards inherit the mask: called before
/// any other thread starts, it is the whole process's. Returns the CPUs left (the mask as it is
/// when `cpu` is already not in it: started off that CPU, as by `scripts/latency.sh --isolate`),
/// or why the mask was not changed (`cpu` the only CPU in it, or not permitted).
pub fn keep_off_cpu(cpu: usize) -> Result<Vec<usize>, String> {
    let mut set = affinity_mask()?;
    if !cpus_of(&set).contains(&cpu) {
        return Ok(cpus_of(&set));
    }
    // SAFETY: cpu is below the set's size in bits (it was found in it).
    unsafe { libc::CPU_CLR(cpu, &mut set) };
    let left = cpus_of(&set);
    if left.is_empty() {
        return Err(format!("CPU {cpu} is the only CPU this process may use"));
    }
    set_affinity_mask(&set)?;
    Ok(left)
}

/// Lowers this process's scheduling priority (the planner runs below the controller).
pub fn lower_priority(nice: i32) {
    // SAFETY: plain syscall.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, 0, nice);
    }
}

static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    TERMINATE.store(true, Ordering::SeqCst);
}

/// Installs SIGINT/SIGTERM handlers that set the flag read by [`terminate_requested`].
pub fn install_termination_handler() {
    // SAFETY: the handler only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// True once SIGINT or SIGTERM arrived.
pub fn terminate_requested() -> bool {
    TERMINATE.load(Ordering::SeqCst)
}

/// Asks the kernel to kill this process when its parent dies (Linux), so no process outlives
/// the launcher. Call first thing in `main` of a child.
pub fn die_with_parent() {
    // SAFETY: plain prctl.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
    }
}

/// The common start of the three process binaries: kill this process with its parent, install
/// the termination flag, read the command line with `parse` (the binary's clap parser: `--help`
/// prints the generated help and exits 0, bad arguments print the parser's error and exit 2),
/// then call `run`. An error of `run` ends the process with exit code 2 and `name: message` on
/// stderr.
pub fn child_main<A>(
    name: &str,
    parse: impl FnOnce() -> A,
    run: impl FnOnce(&A) -> Result<(), String>,
) {
    die_with_parent();
    install_termination_handler();
    let args = parse();
    if let Err(e) = run(&args) {
        eprintln!("{name}: {e}");
        std::process::exit(2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn affinity() -> Vec<usize> {
        cpus_of(&affinity_mask().expect("sched_getaffinity"))
    }

    fn set_affinity(cpus: &[usize]) {
        // SAFETY: cpu_set_t is plain data; the CPUs come from the mask.
        let mut set: libc::cpu_set_t = unsafe { core::mem::zeroed() };
        for &c in cpus {
            unsafe { libc::CPU_SET(c, &mut set) };
        }
        set_affinity_mask(&set).expect("sched_setaffinity");
    }

    #[test]
    fn keep_off_cpu_takes_exactly_that_cpu_out() {
        // The mask is per thread: this test's thread only, restored at the end.
        let before = affinity();
        let cpu = before[0];
        match keep_off_cpu(cpu) {
            Ok(left) => {
                let expect: Vec<usize> = before.iter().copied().filter(|&c| c != cpu).collect();
                assert_eq!(left, expect);
                assert_eq!(affinity(), expect);
                // A CPU no longer in the mask is already off it: nothing changes.
                assert_eq!(keep_off_cpu(cpu), Ok(expect.clone()));
                assert_eq!(affinity(), expect);
                set_affinity(&before);
            }
            Err(e) => {
                // One CPU only: nothing is changed.
                assert_eq!(before.len(), 1, "{e}");
                assert_eq!(affinity(), before);
            }
        }
        // The only CPU allowed cannot be taken out.
        set_affinity(&[cpu]);
        assert!(keep_off_cpu(cpu).is_err());
        assert_eq!(affinity(), [cpu]);
        set_affinity(&before);
    }
}
