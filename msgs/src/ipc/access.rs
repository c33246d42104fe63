//! Who may command: the start-up check of iceoryx2's root directory.
//!
//! iceoryx2 0.10 has no access control. Its shared memory (`/dev/shm/iox2_*`) and its service
//! and node files under the root directory (`Config::global.root_path()`, `/tmp/iceoryx2/` on
//! Linux) belong to the Unix user that created them, and whoever can write that directory can
//! create, replace or remove the daemon's services (a fake `osif/command` server, a removed
//! node). So osifd refuses to start unless the root directory and the path to it can be changed
//! only by osifd's own user (or root):
//!
//! * the root directory, if it exists, is owned by osifd's effective user and writable by
//!   nobody else (no group or other write bit);
//! * every existing ancestor (up to `/`; for a root that does not exist yet, iceoryx2 creates it
//!   below the nearest existing one) is owned by root or osifd's user, and is either not
//!   writable by group or others, or has the sticky bit (like `/tmp`, mode 1777: others may
//!   create their own entries there but cannot rename or delete ours).
//!
//! A symbolic link in the path is followed (`metadata`), and the link's target is what is
//! checked.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// Why the iceoryx2 root is not safe to use.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum AccessError {
    /// The root (or an ancestor) can be written by other users.
    #[error(
        "iceoryx2 root {path}: {what} is writable by other users (mode {mode:04o}); anyone who can write it can replace osifd's services. Fix: `chmod go-w {path}` (or, for a shared directory, `chmod +t {path}`), or point iceoryx2 elsewhere"
    )]
    WritableByOthers {
        /// The directory.
        path: PathBuf,
        /// "the root directory" or "its parent directory".
        what: &'static str,
        /// Its permission bits.
        mode: u32,
    },
    /// The root (or an ancestor) belongs to another user.
    #[error(
        "iceoryx2 root {path}: {what} is owned by uid {owner}, not by osifd's user (uid {me}); its shared memory would not be osifd's. Fix: run osifd as uid {owner}, or remove the directory as that user (`sudo rm -rf {path}`) so osifd creates its own"
    )]
    OwnedByOther {
        /// The directory.
        path: PathBuf,
        /// "the root directory" or "its parent directory".
        what: &'static str,
        /// Its owner.
        owner: u32,
        /// osifd's effective uid.
        me: u32,
    },
    /// Reading the directory's metadata failed for another reason than it not existing.
    #[error("iceoryx2 root {path}: cannot check its permissions: {detail}")]
    Unreadable {
        /// The directory.
        path: PathBuf,
        /// The I/O error.
        detail: String,
    },
}

/// The directory iceoryx2 keeps its service and node files in: the root path of the config
/// osifd creates its nodes with (`Config::default()`, see `ipc::node`).
pub fn ipc_root() -> PathBuf {
    PathBuf::from(
        iceoryx2::config::Config::default()
            .global
            .root_path()
            .as_str(),
    )
}

/// The process's effective uid.
pub fn effective_uid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

const GROUP_OR_OTHER_WRITE: u32 = 0o022;
const STICKY: u32 = 0o1000;

/// Checks `root` (see the module docs) for the user `uid`.
pub fn check_ipc_root(root: &Path, uid: u32) -> Result<(), AccessError> {
    let mut dir = Some(root);
    let mut is_root = true;
    while let Some(d) = dir {
        match std::fs::metadata(d) {
            Ok(m) => {
                let what = if is_root {
                    "the root directory"
                } else {
                    "its parent directory"
                };
                let mode = m.mode() & 0o7777;
                let owner = m.uid();
                if is_root {
                    if owner != uid {
                        return Err(AccessError::OwnedByOther {
                            path: d.to_path_buf(),
                            what,
                            owner,
                            me: uid,
                        });
                    }
                    if mode & GROUP_OR_OTHER_WRITE != 0 {
                        return Err(AccessError::WritableByOthers {
                            path: d.to_path_buf(),
                            what,
                            mode,
                        });
                    }
                } else {
                    if owner != 0 && owner != uid {
                        return Err(AccessError::OwnedByOther {
                            path: d.to_path_buf(),
                            what,
                            owner,
                            me: uid,
                        });
                    }
                    if mode & GROUP_OR_OTHER_WRITE != 0 && mode & STICKY == 0 {
                        return Err(AccessError::WritableByOthers {
                            path: d.to_path_buf(),
                            what,
                            mode,
                        });
                    }
                }
                is_root = false;
            }
            // Not there yet: iceoryx2 creates it (as osifd's user); check what it goes into,
            // as a parent (root- or self-owned, sticky if shared).
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && is_root => {
                return check_parents(d.parent(), uid);
            }
            Err(e) => {
                return Err(AccessError::Unreadable {
                    path: d.to_path_buf(),
                    detail: e.to_string(),
                });
            }
        }
        dir = d.parent();
    }
    Ok(())
}

/// The ancestors of a root that does not exist yet: missing ones are skipped, existing ones
/// checked as parents.
fn check_parents(mut dir: Option<&Path>, uid: u32) -> Result<(), AccessError> {
    while let Some(d) = dir {
        match std::fs::metadata(d) {
            Ok(_) => return check_ancestors_from(d, uid),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => dir = d.parent(),
            Err(e) => {
                return Err(AccessError::Unreadable {
                    path: d.to_path_buf(),
                    detail: e.to_string(),
                });
            }
        }
    }
    Ok(())
}

fn check_ancestors_from(start: &Path, uid: u32) -> Result<(), AccessError> {
    let mut dir = Some(start);
    while let Some(d) = dir {
        let m = std::fs::metadata(d).map_err(|e| AccessError::Unreadable {
            path: d.to_path_buf(),
            detail: e.to_string(),
        })?;
        let mode = m.mode() & 0o7777;
        let owner = m.uid();
        let what = "its parent directory";
        if owner != 0 && owner != uid {
            return Err(AccessError::OwnedByOther {
                path: d.to_path_buf(),
                what,
                owner,
                me: uid,
            });
        }
        if mode & GROUP_OR_OTHER_WRITE != 0 && mode & STICKY == 0 {
            return Err(AccessError::WritableByOthers {
                path: d.to_path_buf(),
                what,
                mode,
            });
        }
        dir = d.parent();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    /// A private scratch directory (mode 0700, ours) under the system temp dir.
    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("osif-access-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir(&d).unwrap();
        chmod(&d, 0o700);
        d
    }

    fn chmod(p: &Path, mode: u32) {
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).unwrap();
    }

    fn me() -> u32 {
        effective_uid()
    }

    #[test]
    fn a_private_root_is_accepted() {
        let base = scratch("private");
        let root = base.join("iceoryx2");
        std::fs::create_dir(&root).unwrap();
        chmod(&root, 0o750);
        assert_eq!(check_ipc_root(&root, me()), Ok(()));
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn a_world_or_group_writable_root_is_refused_naming_it() {
        let base = scratch("writable");
        let root = base.join("iceoryx2");
        std::fs::create_dir(&root).unwrap();
        for mode in [0o777, 0o770, 0o702, 0o1777] {
            chmod(&root, mode);
            let e = check_ipc_root(&root, me()).unwrap_err();
            assert_eq!(
                e,
                AccessError::WritableByOthers {
                    path: root.clone(),
                    what: "the root directory",
                    mode,
                },
                "mode {mode:o}"
            );
            let msg = e.to_string();
            assert!(msg.contains(&root.display().to_string()), "{msg}");
            assert!(msg.contains("chmod go-w"), "{msg}");
        }
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn a_parent_writable_by_others_is_refused_unless_sticky() {
        let base = scratch("parent");
        let shared = base.join("shared");
        let root = shared.join("iceoryx2");
        std::fs::create_dir_all(&root).unwrap();
        chmod(&root, 0o750);
        chmod(&shared, 0o777);
        assert!(matches!(
            check_ipc_root(&root, me()),
            Err(AccessError::WritableByOthers { path, what: "its parent directory", .. }) if path == shared
        ));
        // /tmp semantics: world-writable with the sticky bit is fine for a parent.
        chmod(&shared, 0o1777);
        assert_eq!(check_ipc_root(&root, me()), Ok(()));
        // A root that does not exist yet is checked by the directory it will be created in.
        std::fs::remove_dir(&root).unwrap();
        assert_eq!(check_ipc_root(&root, me()), Ok(()));
        chmod(&shared, 0o777);
        assert!(matches!(
            check_ipc_root(&root.join("deeper"), me()),
            Err(AccessError::WritableByOthers { path, .. }) if path == shared
        ));
        chmod(&shared, 0o700);
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn a_root_owned_by_another_user_is_refused() {
        // Checked as if osifd ran as another uid: the scratch root is then "someone else's".
        let base = scratch("owner");
        let root = base.join("iceoryx2");
        std::fs::create_dir(&root).unwrap();
        chmod(&root, 0o750);
        let other = me().wrapping_add(4242);
        let e = check_ipc_root(&root, other).unwrap_err();
        assert_eq!(
            e,
            AccessError::OwnedByOther {
                path: root.clone(),
                what: "the root directory",
                owner: me(),
                me: other,
            }
        );
        assert!(e.to_string().contains("run osifd as uid"), "{e}");
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn the_default_root_is_the_iceoryx2_one() {
        let r = ipc_root();
        assert!(r.is_absolute(), "{}", r.display());
        assert!(r.to_string_lossy().contains("iceoryx2"), "{}", r.display());
    }
}
