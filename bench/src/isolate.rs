//! `jitter --isolate`: the RT core kept for the RT thread for the length of a measurement, on a
//! machine that was not booted with `isolcpus=` (deploy/README.md, section 3, does it for good).
//! Every other task's CPU affinity and every device interrupt's loses the RT core, and both are
//! put back afterwards; per-CPU kernel threads and per-CPU interrupts refuse and stay (that is
//! expected: they are what `nohz_full` / `rcu_nocbs` deal with).
//!
//! Why: on the 2-core development VM, `jitter`'s late wake-ups were other tasks running on the
//! RT core (the VM's own agent at nice -10, in a system call under `preempt=none` or in a VM
//! exit), found with ftrace (docs/rt-tuning.md, "What the misses were"). This is what `tuna
//! isolate` or `cset shield` do; written here because neither is on a fresh machine (tuna is a
//! Python tool, cset needs cgroup v1) and the measurement must put every task back even when it
//! fails half-way: what was moved is written to a journal first, and a journal left by an
//! interrupted run is undone at the next start.
//!
//! Needs root (CAP_SYS_NICE for other users' tasks, root for `/proc/irq`). Not for the RT path.

use osif_rt::{format_cpu_list, parse_cpu_list, set_thread_affinity, thread_affinity};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The journal's default place: survives the run, not the boot (`/run` is a tmpfs), so a
/// stale one never meets reused task ids of another boot.
pub fn default_journal() -> PathBuf {
    let run = Path::new("/run");
    if run.is_dir() {
        run.join("osif-jitter-isolation")
    } else {
        std::env::temp_dir().join("osif-jitter-isolation")
    }
}

/// One thing whose affinity was narrowed, with what it had.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Moved {
    Task { tid: i32, cpus: Vec<usize> },
    Irq { irq: String, cpus: Vec<usize> },
}

impl Moved {
    fn journal_line(&self) -> String {
        match self {
            Moved::Task { tid, cpus } => format!("task {tid} {}", format_cpu_list(cpus)),
            Moved::Irq { irq, cpus } => format!("irq {irq} {}", format_cpu_list(cpus)),
        }
    }

    fn from_journal_line(line: &str) -> Option<Self> {
        let mut it = line.split_whitespace();
        let (kind, id, cpus) = (it.next()?, it.next()?, parse_cpu_list(it.next()?)?);
        if cpus.is_empty() || it.next().is_some() {
            return None;
        }
        match kind {
            "task" => Some(Moved::Task {
                tid: id.parse().ok()?,
                cpus,
            }),
            "irq" if !id.is_empty() && id.chars().all(|c| c.is_ascii_digit()) => Some(Moved::Irq {
                irq: id.to_string(),
                cpus,
            }),
            _ => None,
        }
    }
}

/// What [`Isolation::apply`] did (the `isolation` object of `jitter`'s reports).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct IsolationSummary {
    pub core: usize,
    pub tasks_moved: usize,
    /// Tasks that may run on the core and elsewhere and refused to leave it (kernel threads
    /// whose affinity the kernel keeps).
    pub tasks_stayed: usize,
    /// Tasks bound to the core alone, left there: per-CPU kernel threads, or whatever someone
    /// pinned there on purpose (worth a look on a robot PC: `ps -eLo pid,psr,comm`).
    pub tasks_pinned: usize,
    pub irqs_moved: usize,
    /// Interrupts that refused (per-CPU, or managed by their driver).
    pub irqs_stayed: usize,
}

/// The RT core emptied of every other task and interrupt that can leave it, until dropped (or
/// [`Isolation::restore`]d).
#[derive(Debug)]
pub struct Isolation {
    moved: Vec<Moved>,
    journal: PathBuf,
    summary: IsolationSummary,
}

impl Isolation {
    /// Moves every task in `tids` (see [`all_task_ids`]) whose affinity holds `core` and some
    /// other core off `core`, and with `irqs` every device interrupt (and the default for new
    /// ones) likewise; writes the journal first. Undoes a stale journal at `journal` first.
    pub fn apply(
        core: usize,
        tids: impl IntoIterator<Item = i32>,
        irqs: bool,
        journal: &Path,
    ) -> Result<Self, String> {
        if journal.exists() {
            let n = restore_journal(journal)?;
            eprintln!(
                "isolation: put back {n} affinities an interrupted run left in {}",
                journal.display()
            );
        }
        let mut moved = Vec::new();
        let mut summary = IsolationSummary {
            core,
            ..IsolationSummary::default()
        };
        // The journal is written before each change (append + flush), so an interruption
        // anywhere leaves no moved task unrecorded.
        let mut file = std::fs::File::create(journal).map_err(|e| {
            format!(
                "--isolate: cannot write its journal {}: {e} (it moves other users' tasks: run as root)",
                journal.display()
            )
        })?;
        let mut record = |m: &Moved| -> Result<(), String> {
            writeln!(file, "{}", m.journal_line())
                .and_then(|()| file.flush())
                .map_err(|e| format!("isolation journal {}: {e}", journal.display()))
        };
        let mut denied = 0usize;
        for tid in tids {
            let Ok(cpus) = thread_affinity(tid) else {
                continue; // gone
            };
            if !cpus.contains(&core) {
                continue;
            }
            if cpus.len() < 2 {
                summary.tasks_pinned += 1;
                continue;
            }
            let narrowed = without(&cpus, core);
            let m = Moved::Task { tid, cpus };
            record(&m)?;
            match set_thread_affinity(tid, &narrowed) {
                Ok(()) => {
                    moved.push(m);
                    summary.tasks_moved += 1;
                }
                Err(e) if e.raw_os_error() == Some(libc::EPERM) => denied += 1,
                Err(_) => summary.tasks_stayed += 1,
            }
        }
        if denied > 0 && summary.tasks_moved == 0 {
            let _ = std::fs::remove_file(journal);
            return Err(format!(
                "--isolate: not permitted to move other tasks off core {core} ({denied} refused): run as root"
            ));
        }
        summary.tasks_stayed += denied;
        if irqs {
            for irq in irq_ids() {
                let path = irq_list_path(&irq);
                let Some(cpus) = std::fs::read_to_string(&path)
                    .ok()
                    .and_then(|s| parse_cpu_list(&s))
                else {
                    continue;
                };
                if !cpus.contains(&core) || cpus.len() < 2 {
                    continue;
                }
                let narrowed = without(&cpus, core);
                let m = Moved::Irq { irq, cpus };
                record(&m)?;
                match std::fs::write(&path, format_cpu_list(&narrowed)) {
                    Ok(()) => {
                        moved.push(m);
                        summary.irqs_moved += 1;
                    }
                    Err(_) => summary.irqs_stayed += 1,
                }
            }
        }
        Ok(Self {
            moved,
            journal: journal.to_path_buf(),
            summary,
        })
    }

    pub fn summary(&self) -> &IsolationSummary {
        &self.summary
    }

    /// Puts every affinity back (tasks that ended meanwhile are skipped) and removes the
    /// journal. Returns how many were put back.
    pub fn restore(mut self) -> usize {
        self.restore_all()
    }

    fn restore_all(&mut self) -> usize {
        let n = self.moved.drain(..).filter(put_back).count();
        let _ = std::fs::remove_file(&self.journal);
        n
    }
}

impl Drop for Isolation {
    fn drop(&mut self) {
        // After `restore` there is nothing left to put back, and no journal.
        self.restore_all();
    }
}

/// Undoes a journal left by an interrupted run; removes it. Returns how many were put back.
pub fn restore_journal(journal: &Path) -> Result<usize, String> {
    let text = std::fs::read_to_string(journal)
        .map_err(|e| format!("isolation journal {}: {e}", journal.display()))?;
    let n = text
        .lines()
        .filter_map(Moved::from_journal_line)
        .filter(put_back)
        .count();
    std::fs::remove_file(journal)
        .map_err(|e| format!("isolation journal {}: {e}", journal.display()))?;
    Ok(n)
}

fn without(cpus: &[usize], core: usize) -> Vec<usize> {
    cpus.iter().copied().filter(|&c| c != core).collect()
}

fn put_back(m: &Moved) -> bool {
    match m {
        Moved::Task { tid, cpus } => set_thread_affinity(*tid, cpus).is_ok(),
        Moved::Irq { irq, cpus } => {
            std::fs::write(irq_list_path(irq), format_cpu_list(cpus)).is_ok()
        }
    }
}

/// Every thread of every process (`/proc/*/task/*`), this one's included.
pub fn all_task_ids() -> Vec<i32> {
    let mut tids = Vec::new();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return tids;
    };
    for p in procs.flatten() {
        if !p
            .file_name()
            .to_string_lossy()
            .chars()
            .all(|c| c.is_ascii_digit())
        {
            continue;
        }
        if let Ok(tasks) = std::fs::read_dir(p.path().join("task")) {
            tids.extend(
                tasks
                    .flatten()
                    .filter_map(|t| t.file_name().to_string_lossy().parse::<i32>().ok()),
            );
        }
    }
    tids
}

/// The device interrupts (`/proc/irq/N`). Interrupts requested during the run get the default
/// affinity (`/proc/irq/default_smp_affinity`, left alone: none appear in a measurement).
fn irq_ids() -> Vec<String> {
    let mut ids = Vec::new();
    if let Ok(dir) = std::fs::read_dir("/proc/irq") {
        ids.extend(
            dir.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.chars().all(|c| c.is_ascii_digit())),
        );
    }
    ids
}

fn irq_list_path(irq: &str) -> PathBuf {
    PathBuf::from(format!("/proc/irq/{irq}/smp_affinity_list"))
}

/// The calling thread's id.
pub fn gettid() -> i32 {
    // SAFETY: gettid takes nothing and cannot fail.
    unsafe { libc::gettid() }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn journal_lines_read_back_as_written_and_garbage_is_skipped() {
        for m in [
            Moved::Task {
                tid: 42,
                cpus: vec![0, 1, 3],
            },
            Moved::Irq {
                irq: "36".into(),
                cpus: vec![0, 1],
            },
        ] {
            assert_eq!(Moved::from_journal_line(&m.journal_line()), Some(m));
        }
        for bad in [
            "",
            "task",
            "task x 0-1",
            "task 1",
            "task 1 ",
            "irq ../x 0",
            "irq default 0",
            "cpu 1 0",
            "task 1 0 9",
        ] {
            assert_eq!(Moved::from_journal_line(bad), None, "{bad:?}");
        }
    }

    /// On threads of its own only (never the machine's): a thread that may run on the core
    /// leaves it, one already off it is untouched, both get back exactly what they had, and
    /// the journal is gone. Without a second core there is nothing to move.
    #[test]
    fn isolating_a_core_moves_the_given_threads_off_it_and_puts_them_back() {
        let (tx, rx) = std::sync::mpsc::channel();
        let (stop_tx, stop_rx) = std::sync::mpsc::channel::<()>();
        let worker = std::thread::spawn(move || {
            tx.send(gettid()).unwrap();
            let _ = stop_rx.recv();
        });
        let tid = rx.recv().unwrap();
        let before = thread_affinity(tid).unwrap();
        let core = *before.iter().max().unwrap();
        let dir = std::env::temp_dir().join(format!("osif-isolate-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let journal = dir.join("journal");
        let iso = Isolation::apply(core, [tid, i32::MAX], false, &journal).unwrap();
        if before.len() < 2 {
            assert_eq!(iso.summary().tasks_moved, 0);
        } else {
            assert_eq!(iso.summary().tasks_moved, 1);
            let during = thread_affinity(tid).unwrap();
            assert!(!during.contains(&core));
            assert_eq!(during.len(), before.len() - 1);
            // What an interruption would leave behind: the thread and its set.
            let text = std::fs::read_to_string(&journal).unwrap();
            assert_eq!(
                text.trim(),
                format!("task {tid} {}", format_cpu_list(&before))
            );
        }
        assert_eq!(iso.restore(), usize::from(before.len() >= 2));
        assert_eq!(thread_affinity(tid).unwrap(), before);
        assert!(!journal.exists());
        // A journal left by a run that died is undone at the next start.
        if before.len() >= 2 {
            set_thread_affinity(tid, &without(&before, core)).unwrap();
            std::fs::write(
                &journal,
                format!("task {tid} {}\n", format_cpu_list(&before)),
            )
            .unwrap();
            let iso = Isolation::apply(core, [], false, &journal).unwrap();
            assert_eq!(thread_affinity(tid).unwrap(), before);
            drop(iso);
            assert!(!journal.exists());
        }
        stop_tx.send(()).unwrap();
        worker.join().unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
