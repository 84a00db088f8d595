//! The CPU priority of the control processes. On a shared computer (the robot's onboard one,
//! a CI machine) anything else that wants the cores, a flood's sender included, delays the
//! loop as much as it delays anything else: `up` raises its own priority before it starts its
//! children, who inherit it (Linux keeps a nice value per thread, and a new thread or child
//! process takes its parent's).

/// The nice value `up` gives itself and its children when it may (root or `CAP_SYS_NICE`).
pub const CONTROL_NICE: i32 = -10;

/// Why the priority could not be raised.
#[derive(Debug, thiserror::Error)]
pub enum PriorityError {
    /// The threads of this process could not be listed.
    #[error("cannot list this process's threads in /proc/self/task: {0}")]
    Threads(std::io::Error),
    /// The kernel refused the nice value for a thread (usually: not root, no `CAP_SYS_NICE`).
    #[error(
        "cannot set nice {nice} on thread {tid}: {source} (run as root or grant CAP_SYS_NICE)"
    )]
    Refused {
        /// The nice value asked for.
        nice: i32,
        /// The thread.
        tid: u32,
        /// The kernel's answer.
        source: std::io::Error,
    },
}

/// Sets `nice` on every thread of this process (threads and child processes started later
/// inherit it from the thread that starts them). Returns how many threads were set.
pub fn set_process_nice(nice: i32) -> Result<usize, PriorityError> {
    let mut set = 0;
    for task in std::fs::read_dir("/proc/self/task").map_err(PriorityError::Threads)? {
        let task = task.map_err(PriorityError::Threads)?;
        let Some(tid) = task
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        // SAFETY: setpriority reads its three integer arguments and touches no memory of ours.
        let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, nice) };
        if r != 0 {
            let source = std::io::Error::last_os_error();
            if source.raw_os_error() == Some(libc::ESRCH) {
                continue; // the thread ended since it was listed
            }
            return Err(PriorityError::Refused { nice, tid, source });
        }
        set += 1;
    }
    Ok(set)
}

/// The nice value of the calling thread.
pub fn thread_nice() -> i32 {
    // SAFETY: as above; `who` 0 is the calling thread.
    unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_thread_and_every_later_thread_take_the_nice_value() {
        // Lowering the priority needs no privilege; raising it back would.
        let before = thread_nice();
        let target = (before + 1).min(19);
        let running = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(300));
            thread_nice()
        });
        assert!(set_process_nice(target).unwrap() >= 2);
        assert_eq!(thread_nice(), target);
        assert_eq!(running.join().unwrap(), target, "a thread already running");
        let later = std::thread::spawn(thread_nice).join().unwrap();
        assert_eq!(later, target, "a thread started later");
    }
}
