//! Real-time scheduling of the control processes (`--rt`): every thread of the process at
//! `SCHED_FIFO` with a chosen priority, optionally pinned to a set of CPUs, as a real-time
//! robot stack runs its control threads. Threads started later inherit both from the thread
//! that starts them (glibc's default `PTHREAD_INHERIT_SCHED`), so a process applies it first
//! thing, before its runtime and its Zenoh session start their threads.
//!
//! Without the privilege (root, `CAP_SYS_NICE`, or an `RLIMIT_RTPRIO` of at least the
//! priority) the kernel refuses; the process then says so once and runs as it would without
//! `--rt`. Under `SCHED_FIFO` the nice value (`up --nice`) no longer applies: a real-time
//! thread runs before every normal thread whatever its nice value.

use std::fmt;
use std::str::FromStr;

use clap::Args;

/// The priority `--rt` uses unless told: below the kernel's threaded interrupt handlers (50
/// on a PREEMPT_RT kernel), so that the network card's interrupts are not held off by the
/// loop, and above every normal thread.
pub const DEFAULT_RT_PRIORITY: u8 = 40;

/// The real-time flags of a control process.
#[derive(Args, Debug, Clone, Default, PartialEq, Eq)]
pub struct RtArgs {
    /// Run the control threads at SCHED_FIFO (real-time scheduling): needs root, CAP_SYS_NICE
    /// (`sudo setcap cap_sys_nice+ep $(which auvms)`) or an RLIMIT_RTPRIO of at least the
    /// priority (`ulimit -r 99` in /etc/security/limits.conf); without it a warning and the
    /// normal scheduling. Under SCHED_FIFO --nice no longer applies.
    #[arg(long)]
    pub rt: bool,
    /// With --rt: the SCHED_FIFO priority, 1 (lowest) to 99.
    #[arg(long, value_name = "PRIO", default_value_t = DEFAULT_RT_PRIORITY, requires = "rt",
          value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: u8,
    /// With --rt: the CPUs the control threads may run on, e.g. `1` or `0,2-3` [default: all].
    #[arg(long, value_name = "CPUS", requires = "rt")]
    pub rt_cpus: Option<CpuList>,
}

impl RtArgs {
    /// The flags again, for a child's command line (empty without --rt).
    pub fn to_args(&self) -> Vec<String> {
        if !self.rt {
            return Vec::new();
        }
        let mut v = vec![
            "--rt".to_string(),
            "--rt-priority".to_string(),
            self.rt_priority.to_string(),
        ];
        if let Some(c) = &self.rt_cpus {
            v.extend(["--rt-cpus".to_string(), c.to_string()]);
        }
        v
    }

    /// Applies --rt to this process (every thread it has, and so every later one); `None`
    /// without --rt. The error says what the kernel refused and how to allow it.
    pub fn apply(&self) -> Option<Result<usize, RtError>> {
        self.rt.then(|| {
            if let Some(cpus) = &self.rt_cpus {
                set_affinity(cpus)?;
            }
            set_process_fifo(self.rt_priority)
        })
    }

    /// Applies --rt, and on a refusal warns once that the process runs with the normal
    /// scheduling (`who`: the process, in the warning).
    pub fn apply_or_warn(&self, who: &str) {
        if let Some(Err(e)) = self.apply() {
            tracing::warn!("{who}: --rt: {e}; running with the normal scheduling");
        }
    }
}

/// A set of CPUs as `taskset -c` spells it: `1`, `0,2`, `1-3`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CpuList(pub Vec<usize>);

impl FromStr for CpuList {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut cpus = Vec::new();
        for part in s.split(',') {
            let bad =
                || format!("'{part}' in '{s}': a CPU list is numbers and ranges, e.g. 1 or 0,2-3");
            let (a, b) = part.split_once('-').unwrap_or((part, part));
            let (a, b): (usize, usize) = (
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            );
            if a > b || b >= MAX_CPUS {
                return Err(format!("{} (CPUs 0..{MAX_CPUS})", bad()));
            }
            cpus.extend(a..=b);
        }
        cpus.sort_unstable();
        cpus.dedup();
        Ok(Self(cpus))
    }
}

impl fmt::Display for CpuList {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s: Vec<String> = self.0.iter().map(usize::to_string).collect();
        f.write_str(&s.join(","))
    }
}

/// CPUs a list may name (the kernel's `cpu_set_t` holds 1024).
const MAX_CPUS: usize = 1024;

/// What the kernel refused.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    /// The threads of this process could not be listed.
    #[error("cannot list this process's threads in /proc/self/task: {0}")]
    Threads(std::io::Error),
    /// `sched_setscheduler` refused.
    #[error(
        "cannot run thread {tid} at SCHED_FIFO priority {priority}: {source} (run as root, \
         grant CAP_SYS_NICE with `setcap cap_sys_nice+ep` on the auvms executable, or raise \
         RLIMIT_RTPRIO to {priority} with `ulimit -r {priority}`)"
    )]
    Fifo {
        /// The thread.
        tid: u32,
        /// The priority asked for.
        priority: u8,
        /// The kernel's answer.
        source: std::io::Error,
    },
    /// `sched_setaffinity` refused.
    #[error("cannot pin the process to CPUs {cpus}: {source} (check the CPUs exist: nproc)")]
    Affinity {
        /// The CPUs asked for.
        cpus: CpuList,
        /// The kernel's answer.
        source: std::io::Error,
    },
}

fn threads() -> Result<Vec<u32>, RtError> {
    let mut tids = Vec::new();
    for task in std::fs::read_dir("/proc/self/task").map_err(RtError::Threads)? {
        let task = task.map_err(RtError::Threads)?;
        if let Some(tid) = task.file_name().to_str().and_then(|s| s.parse().ok()) {
            tids.push(tid);
        }
    }
    Ok(tids)
}

/// Sets `SCHED_FIFO` at `priority` on every thread of this process (later threads inherit
/// it); returns how many threads were set.
pub fn set_process_fifo(priority: u8) -> Result<usize, RtError> {
    let mut set = 0;
    for tid in threads()? {
        let param = libc::sched_param {
            sched_priority: i32::from(priority),
        };
        // SAFETY: sched_setscheduler reads `param`, which lives across the call.
        let r = unsafe { libc::sched_setscheduler(tid as libc::pid_t, libc::SCHED_FIFO, &param) };
        if r != 0 {
            let source = std::io::Error::last_os_error();
            if source.raw_os_error() == Some(libc::ESRCH) {
                continue; // the thread ended since it was listed
            }
            return Err(RtError::Fifo {
                tid,
                priority,
                source,
            });
        }
        set += 1;
    }
    Ok(set)
}

/// Pins every thread of this process to `cpus` (later threads inherit it).
pub fn set_affinity(cpus: &CpuList) -> Result<(), RtError> {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes inside it (indices are
    // below MAX_CPUS, its size), and sched_setaffinity reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in &cpus.0 {
            libc::CPU_SET(c, &mut set);
        }
        for tid in threads()? {
            let r = libc::sched_setaffinity(
                tid as libc::pid_t,
                std::mem::size_of::<libc::cpu_set_t>(),
                &set,
            );
            if r != 0 {
                let source = std::io::Error::last_os_error();
                if source.raw_os_error() == Some(libc::ESRCH) {
                    continue;
                }
                return Err(RtError::Affinity {
                    cpus: cpus.clone(),
                    source,
                });
            }
        }
    }
    Ok(())
}

/// The calling thread's scheduling policy and priority (`SCHED_OTHER` is 0).
pub fn thread_policy() -> (i32, i32) {
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: both calls take the calling thread (0) and write only `param`.
    unsafe {
        let policy = libc::sched_getscheduler(0);
        libc::sched_getparam(0, &mut param);
        (policy, param.sched_priority)
    }
}

/// Whether this process may run threads at `SCHED_FIFO` `priority`: tried on a thread of its
/// own, which ends at once (the caller's scheduling is not changed).
pub fn fifo_allowed(priority: u8) -> Result<(), String> {
    std::thread::spawn(move || {
        let param = libc::sched_param {
            sched_priority: i32::from(priority),
        };
        // SAFETY: as in set_process_fifo; pid 0 is this (short-lived) thread.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        match r {
            0 => Ok(()),
            _ => Err(RtError::Fifo {
                tid: 0,
                priority,
                source: std::io::Error::last_os_error(),
            }
            .to_string()),
        }
    })
    .join()
    .unwrap_or_else(|_| Err("the probe thread panicked".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_as_taskset_spells_them_and_bad_ones_say_why() {
        assert_eq!("1".parse::<CpuList>().unwrap().0, vec![1]);
        assert_eq!("0,2-3,2".parse::<CpuList>().unwrap().0, vec![0, 2, 3]);
        assert_eq!("0,2-3".parse::<CpuList>().unwrap().to_string(), "0,2,3");
        for bad in ["", "a", "3-1", "1-", "5000"] {
            let e = bad.parse::<CpuList>().unwrap_err();
            assert!(e.contains("a CPU list is numbers"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_flags_go_to_a_child_as_they_were_given() {
        let off = RtArgs::default();
        assert!(off.to_args().is_empty());
        assert!(off.apply().is_none());
        let on = RtArgs {
            rt: true,
            rt_priority: 30,
            rt_cpus: Some("1".parse().unwrap()),
        };
        assert_eq!(
            on.to_args(),
            ["--rt", "--rt-priority", "30", "--rt-cpus", "1"]
        );
    }

    #[test]
    fn a_refused_or_granted_fifo_is_said_and_the_probe_leaves_the_caller_alone() {
        let before = thread_policy();
        match fifo_allowed(10) {
            // Privileged: a thread set to FIFO reports it.
            Ok(()) => {
                let got = std::thread::spawn(|| {
                    let param = libc::sched_param { sched_priority: 10 };
                    // SAFETY: as in set_process_fifo, on this thread.
                    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
                    assert_eq!(r, 0);
                    thread_policy()
                })
                .join()
                .unwrap();
                assert_eq!(got, (libc::SCHED_FIFO, 10));
            }
            Err(e) => assert!(
                e.contains("CAP_SYS_NICE") && e.contains("ulimit -r 10"),
                "{e}"
            ),
        }
        assert_eq!(thread_policy(), before);
    }
}
