//! Process plumbing shared by the binaries: realtime set-up (SCHED_FIFO, mlockall, CPU
//! pinning, each falling back with a warning), absolute-deadline sleeping on CLOCK_MONOTONIC,
//! termination flags, and a small command-line reader.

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

/// A tiny command-line reader: positional arguments and `--flag [value]` options.
#[derive(Debug, Clone)]
pub struct Args {
    /// Positional arguments in order.
    pub positional: Vec<String>,
    opts: Vec<(String, Option<String>)>,
}

impl Args {
    /// Splits `args` (without the program name). `with_value` lists the options that take a
    /// value; any other `--x` is a switch.
    pub fn parse(
        args: impl IntoIterator<Item = String>,
        with_value: &[&str],
    ) -> Result<Self, String> {
        let mut positional = Vec::new();
        let mut opts = Vec::new();
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            if let Some(name) = a.strip_prefix("--") {
                let (name, inline) = match name.split_once('=') {
                    Some((n, v)) => (n.to_string(), Some(v.to_string())),
                    None => (name.to_string(), None),
                };
                if with_value.contains(&name.as_str()) {
                    let v = match inline {
                        Some(v) => v,
                        None => it.next().ok_or_else(|| format!("--{name} needs a value"))?,
                    };
                    opts.push((name, Some(v)));
                } else {
                    opts.push((name, inline));
                }
            } else if a == "-h" {
                opts.push(("help".into(), None));
            } else {
                positional.push(a);
            }
        }
        Ok(Self { positional, opts })
    }

    /// True when switch `--name` was given.
    pub fn flag(&self, name: &str) -> bool {
        self.opts.iter().any(|(n, _)| n == name)
    }

    /// The value of `--name`, if given.
    pub fn value(&self, name: &str) -> Option<&str> {
        self.opts
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .and_then(|(_, v)| v.as_deref())
    }

    /// Every option name given that is not in `known`.
    pub fn unknown(&self, known: &[&str]) -> Vec<String> {
        self.opts
            .iter()
            .filter(|(n, _)| !known.contains(&n.as_str()))
            .map(|(n, _)| format!("--{n}"))
            .collect()
    }
}

/// The common start of the three process binaries: kill this process with its parent, install
/// the termination flag, read the command line (one `SCENARIO.toml` and the options in
/// `switches` and `with_value`), print `help` for `--help`, then call `run`. Any error ends the
/// process with exit code 2 and `name: message` on stderr.
pub fn child_main(
    name: &str,
    help: &str,
    with_value: &[&str],
    switches: &[&str],
    run: impl FnOnce(&Args) -> Result<(), String>,
) {
    die_with_parent();
    install_termination_handler();
    let fail = |msg: &str| -> ! {
        eprintln!("{name}: {msg}");
        std::process::exit(2);
    };
    let args = Args::parse(std::env::args().skip(1), with_value).unwrap_or_else(|e| fail(&e));
    if args.flag("help") {
        print!("{help}");
        return;
    }
    let known: Vec<&str> = with_value
        .iter()
        .chain(switches)
        .copied()
        .chain(["help"])
        .collect();
    let unknown = args.unknown(&known);
    if !unknown.is_empty() || args.positional.len() != 1 {
        fail(&format!(
            "expected one SCENARIO.toml and known options (unknown: {unknown:?}); see --help"
        ));
    }
    if let Err(e) = run(&args) {
        fail(&e);
    }
}
