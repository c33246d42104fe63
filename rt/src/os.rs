//! The OS side of real time, for the RT thread's setup (mlockall, affinity, SCHED_FIFO, timer
//! slack, stack prefault) and the two calls the loop makes per cycle (the monotonic clock and
//! the absolute-deadline sleep). Everything here but [`now_ns`] and [`sleep_until_ns`] is setup.

use std::time::Duration;
/// What to do when a real-time setting cannot be applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Realtime {
    /// A failed step is an error: osifd does not start.
    Enforce,
    /// A failed step is a warning: osifd runs without it (laptops, CI).
    Ignore,
}

/// The OS side of real time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtSettings {
    pub cpu: Option<usize>,
    pub priority: i32,
    /// Ask for SCHED_FIFO `priority`. `false` for a loop that never sleeps (lockstep at full
    /// speed): a SCHED_FIFO thread that never blocks owns its core, starving every other
    /// thread pinned there (another daemon's RT thread included) up to the kernel's RT
    /// throttling.
    pub sched_fifo: bool,
    pub realtime: Realtime,
    pub stack_kib: usize,
    pub timer_slack_ns: u64,
}

/// What the OS granted.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RtGranted {
    pub mlockall: bool,
    pub cpu: Option<usize>,
    pub sched_fifo: bool,
    pub timer_slack: bool,
    /// What failed, for the log (setup; allocation is fine here).
    pub failures: Vec<String>,
}

/// A real-time step failed under `realtime = "enforce"`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("real-time setup failed (realtime = \"enforce\"): {0}")]
pub struct RtSetupError(pub String);

/// Keeps the calling (non-RT) thread off `rt_core`: its affinity becomes the cores it may
/// already use (a systemd unit's `CPUAffinity=`, `taskset`) less `rt_core`, so the threads it
/// starts afterwards (they inherit it) never compete with the RT thread for its core, and none
/// is moved to a core the process was kept from. Setup; best effort: returns whether the kernel
/// accepted it, `false` when no other core is left (a 1-core machine).
pub fn keep_off_core(rt_core: usize) -> bool {
    if rt_core >= libc::CPU_SETSIZE as usize {
        return false;
    }
    let Ok(cpus) = thread_affinity(0) else {
        return false;
    };
    let rest: Vec<usize> = cpus.into_iter().filter(|&c| c != rt_core).collect();
    !rest.is_empty() && set_thread_affinity(0, &rest).is_ok()
}

/// A thread's CPU affinity (`tid` 0: the calling thread), sorted. Setup.
pub fn thread_affinity(tid: i32) -> std::io::Result<Vec<usize>> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set that sched_getaffinity fills; CPU_ISSET
    // reads within it (c < CPU_SETSIZE).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok((0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect())
    }
}

/// Sets a thread's CPU affinity (`tid` 0: the calling thread); cores beyond CPU_SETSIZE are
/// ignored. Setup.
pub fn set_thread_affinity(tid: i32, cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: as in `thread_affinity`; CPU_SET only for cores below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// The cores the kernel isolates (`isolcpus=`, `/sys/devices/system/cpu/isolated`); empty when
/// it isolates none or does not say.
pub fn isolated_cores() -> Vec<usize> {
    std::fs::read_to_string("/sys/devices/system/cpu/isolated")
        .ok()
        .and_then(|s| parse_cpu_list(&s))
        .unwrap_or_default()
}

/// The RT thread's default core (`[rt] cpu` absent): the last core the kernel isolates
/// (`isolcpus=`, listed in `/sys/devices/system/cpu/isolated`) when it isolates any, else the
/// last core the calling thread may run on (the kernel and other work keep core 0). The
/// isolated cores come first because `isolcpus=` leaves them out of every process's affinity:
/// "the last core we may run on" would be a housekeeping core on exactly the PC laid out for
/// real time (deploy/README.md, section 3).
pub fn default_rt_core() -> Option<usize> {
    let isolated = isolated_cores();
    let allowed: Vec<usize> = core_affinity::get_core_ids()
        .map(|ids| ids.iter().map(|c| c.id).collect())
        .unwrap_or_default();
    choose_rt_core(&isolated, &allowed)
}

/// [`default_rt_core`]'s rule: the last isolated core, else the last allowed one.
pub fn choose_rt_core(isolated: &[usize], allowed: &[usize]) -> Option<usize> {
    isolated
        .iter()
        .max()
        .or_else(|| allowed.iter().max())
        .copied()
}

/// A kernel CPU list (`0-2,5`, as in `/sys/devices/system/cpu/isolated` and
/// `/proc/irq/N/smp_affinity_list`), sorted and without duplicates; an empty or blank text is
/// the empty list. `None` for anything else. Cores beyond 4095 are refused (no such machine;
/// it bounds what a corrupt file can make us allocate).
pub fn parse_cpu_list(text: &str) -> Option<Vec<usize>> {
    const MAX_CPU: usize = 4095;
    let mut cpus = Vec::new();
    for part in text.trim().split(',').filter(|p| !p.trim().is_empty()) {
        let (lo, hi) = match part.trim().split_once('-') {
            Some((a, b)) => (a.trim().parse().ok()?, b.trim().parse().ok()?),
            None => {
                let c: usize = part.trim().parse().ok()?;
                (c, c)
            }
        };
        if lo > hi || hi > MAX_CPU {
            return None;
        }
        cpus.extend(lo..=hi);
    }
    cpus.sort_unstable();
    cpus.dedup();
    Some(cpus)
}

/// A CPU list in the kernel's form (`0-2,5`; empty for none), [`parse_cpu_list`]'s inverse.
pub fn format_cpu_list(cpus: &[usize]) -> String {
    let mut sorted = cpus.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let mut parts = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let start = sorted[i];
        while i + 1 < sorted.len() && sorted[i + 1] == sorted[i] + 1 {
            i += 1;
        }
        parts.push(if sorted[i] == start {
            start.to_string()
        } else {
            format!("{start}-{}", sorted[i])
        });
        i += 1;
    }
    parts.join(",")
}

/// Applies the settings to the calling thread (call it first thing on the RT thread).
pub fn setup_current_thread(s: &RtSettings) -> Result<RtGranted, RtSetupError> {
    let mut g = RtGranted::default();
    // SAFETY: mlockall takes flags only; it affects the whole process's memory.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        g.mlockall = true;
    } else {
        g.failures
            .push(format!("mlockall: {}", std::io::Error::last_os_error()));
    }
    let cpu = s.cpu.or_else(default_rt_core);
    if let Some(cpu) = cpu {
        if core_affinity::set_for_current(core_affinity::CoreId { id: cpu }) {
            g.cpu = Some(cpu);
        } else {
            g.failures.push(format!("affinity to core {cpu} refused"));
        }
    }
    let param = libc::sched_param {
        sched_priority: s.priority,
    };
    if !s.sched_fifo {
        // Not asked for (a loop that never sleeps): normal scheduling, not a failure.
    } else if unsafe {
        // SAFETY: a valid sched_param for the calling thread (pid 0).
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &param)
    } == 0
    {
        g.sched_fifo = true;
    } else {
        g.failures.push(format!(
            "SCHED_FIFO priority {}: {} (needs CAP_SYS_NICE or LimitRTPRIO)",
            s.priority,
            std::io::Error::last_os_error()
        ));
    }
    // SAFETY: PR_SET_TIMERSLACK takes an integer argument.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, s.timer_slack_ns as libc::c_ulong) } == 0 {
        g.timer_slack = true;
    }
    prefault_stack();
    if s.realtime == Realtime::Enforce && !g.failures.is_empty() {
        return Err(RtSetupError(g.failures.join("; ")));
    }
    Ok(g)
}

/// Touches the stack the RT thread will use, down to 64 KiB above its end, so no page fault
/// happens in the loop (with mlockall granted the whole stack is resident anyway; this matters
/// when it is not). The depth is bounded by the real stack limit (`pthread_getattr_np`), not by
/// an estimate of frame sizes, so debug builds with larger frames cannot overflow.
#[inline(never)]
fn prefault_stack() {
    const CHUNK: usize = 16 * 1024;
    const MARGIN: usize = 64 * 1024;
    let Some(low) = stack_low_address() else {
        return;
    };
    #[inline(never)]
    fn touch(limit: usize) {
        let mut buf = [0u8; CHUNK];
        std::hint::black_box(&mut buf);
        let here = buf.as_ptr() as usize;
        if here > limit + 2 * CHUNK {
            touch(limit);
        }
        std::hint::black_box(&buf);
    }
    touch(low + MARGIN);
}

/// The lowest address of the calling thread's stack.
fn stack_low_address() -> Option<usize> {
    // SAFETY: pthread_getattr_np fills a zeroed attr for the calling thread; it is destroyed
    // after use; the out-pointers are valid locals.
    unsafe {
        let mut attr: libc::pthread_attr_t = std::mem::zeroed();
        if libc::pthread_getattr_np(libc::pthread_self(), &mut attr) != 0 {
            return None;
        }
        let mut addr: *mut libc::c_void = std::ptr::null_mut();
        let mut size: libc::size_t = 0;
        let r = libc::pthread_attr_getstack(&attr, &mut addr, &mut size);
        libc::pthread_attr_destroy(&mut attr);
        (r == 0).then_some(addr as usize)
    }
}

pub(crate) fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec out-pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64).wrapping_mul(1_000_000_000) + ts.tv_nsec as u64
}

pub(crate) fn sleep_until_ns(t: u64) {
    let ts = libc::timespec {
        tv_sec: (t / 1_000_000_000) as libc::time_t,
        tv_nsec: (t % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: absolute sleep on the monotonic clock; EINTR just ends the sleep early, which the
    // loop treats as a normal (early) wake-up and sleeps again.
    loop {
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
    }
}

/// Busy-waits until the monotonic clock reaches `t` (ns); returns at once when it has. RT-safe:
/// only the vDSO clock, no syscall.
pub(crate) fn spin_until_ns(t: u64) {
    while now_ns() < t {
        std::hint::spin_loop();
    }
}

/// A relative pause for non-RT code.
pub fn pause(d: Duration) {
    std::thread::sleep(d);
}

/// Gives the calling (non-RT) thread SCHED_FIFO `priority` (0: leaves it alone) and a 1 ns
/// timer slack, for the service thread: it sleeps between events, so a real-time priority only
/// makes its wake-ups prompt under load. Not for the RT thread ([`setup_current_thread`]).
pub fn set_service_thread_priority(priority: u8) -> Result<(), String> {
    // SAFETY: PR_SET_TIMERSLACK takes an integer argument.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
    if priority == 0 {
        return Ok(());
    }
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: a valid sched_param for the calling thread (pid 0).
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(format!(
            "SCHED_FIFO priority {priority} for the service thread: {}",
            std::io::Error::last_os_error()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn allowed() -> Vec<usize> {
        thread_affinity(0).unwrap()
    }

    /// On a thread of its own (the affinity is per thread): the core leaves the thread's set,
    /// nothing else changes, and no core it did not have is added.
    #[test]
    fn keeping_off_a_core_narrows_the_threads_own_affinity() {
        std::thread::spawn(|| {
            let before = allowed();
            let core = *before.iter().max().unwrap();
            let kept = keep_off_core(core);
            let after = allowed();
            if before.len() < 2 {
                assert!(!kept, "no other core to go to");
                assert_eq!(after, before);
            } else {
                assert!(kept);
                let expected: Vec<usize> = before.into_iter().filter(|&c| c != core).collect();
                assert_eq!(after, expected);
                // The RT thread's default core is found before narrowing (daemon's
                // place_non_rt_threads): afterwards "the last core" is another one (on a
                // kernel that isolates none; an isolated core is the default either way).
                if isolated_cores().is_empty() {
                    assert_ne!(default_rt_core(), Some(core));
                }
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn cpu_lists_read_and_write_the_kernels_form() {
        assert_eq!(parse_cpu_list("0-2,5\n"), Some(vec![0, 1, 2, 5]));
        assert_eq!(parse_cpu_list("7"), Some(vec![7]));
        assert_eq!(parse_cpu_list(""), Some(vec![]));
        assert_eq!(parse_cpu_list("\n"), Some(vec![]));
        assert_eq!(parse_cpu_list("3,1-2,2"), Some(vec![1, 2, 3]));
        for bad in ["a", "2-1", "1-", "-1", "0-99999", "1;2"] {
            assert_eq!(parse_cpu_list(bad), None, "{bad:?}");
        }
        assert_eq!(format_cpu_list(&[5, 0, 1, 2, 7, 8]), "0-2,5,7-8");
        assert_eq!(format_cpu_list(&[]), "");
        for cpus in [vec![0], vec![0, 1], vec![1, 3, 4, 5, 9]] {
            assert_eq!(parse_cpu_list(&format_cpu_list(&cpus)), Some(cpus));
        }
    }

    /// `isolcpus=7` on an 8-core PC: every process's affinity is 0-6, and the RT thread's
    /// default must still be the isolated core; without isolation, the last allowed core.
    #[test]
    fn the_default_rt_core_is_the_isolated_one_when_the_kernel_isolates_any() {
        let housekeeping: Vec<usize> = (0..7).collect();
        assert_eq!(choose_rt_core(&[7], &housekeeping), Some(7));
        assert_eq!(choose_rt_core(&[6, 7], &[0, 1, 2, 3, 4, 5]), Some(7));
        assert_eq!(choose_rt_core(&[], &[0, 1]), Some(1));
        assert_eq!(choose_rt_core(&[], &[]), None);
    }
}
