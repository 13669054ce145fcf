//! The iceoryx2 root folder: which one (the same rule in every program),
//! whether the daemon may trust it, and why a tool cannot use it.
//!
//! Every program of the workspace resolves the root by [`root_dir`]: the
//! configured `[ipc] root`, else [`default_root`], `/tmp/iceoryx2-<uid>`,
//! one per user (docs/ipc.md, N2), and tells iceoryx2 so (its own default,
//! `/tmp/iceoryx2`, is shared by every user of the machine).
//!
//! Whoever can write the root can create the daemon's services before it
//! does, with settings of their own, and publish fake ticks beside it (a
//! logger would record them). So the daemon starts only on a root that is
//! its own: the folder and its `services` and `nodes` folders owned by the
//! daemon's user and writable by no one else, and every service file in it
//! the daemon's user's. A root that does not exist yet is created by
//! iceoryx2 (mode 0750).
//!
//! iceoryx2 0.10 creates every shared-memory segment and service file for
//! its owner only (0600, whatever the umask), so only the daemon's user (and
//! root) can open the services: tools run as that user. When a tool cannot
//! create its node, [`explain`] names the folder, its owner and mode, and
//! the key to change, instead of iceoryx2's `InternalError`.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use super::IpcConfig;

/// The default root's name before the user's id: `/tmp/iceoryx2-<uid>`.
pub const DEFAULT_ROOT_STEM: &str = "/tmp/iceoryx2-";

/// The iceoryx2 root when `[ipc] root` is empty: `/tmp/iceoryx2-<uid>`,
/// the effective user's. It depends on the user alone (not on the
/// session's environment), so every program that user runs, from a
/// terminal, over ssh, from cron or under `sudo -u`, finds the same one.
pub fn default_root() -> PathBuf {
    PathBuf::from(format!("{DEFAULT_ROOT_STEM}{}", euid()))
}

/// The iceoryx2 root this configuration uses: `[ipc] root`, else
/// [`default_root`].
pub fn root_dir(config: &IpcConfig) -> PathBuf {
    if config.root.is_empty() {
        default_root()
    } else {
        PathBuf::from(&config.root)
    }
}

/// Service files looked at, at most (a root holds a few dozen).
const FILES_CHECKED: usize = 10_000;

fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

fn refuse(dir: &Path, why: String) -> String {
    format!(
        "iceoryx2 root {}: {why}; the daemon publishes only under a root of its own (remove it, or set [ipc] root to a folder of this user's)",
        dir.display()
    )
}

/// Refuses a root (or a folder or service file in it) that belongs to
/// another user or that others may write.
pub fn trust(config: &IpcConfig) -> Result<(), String> {
    let root = root_dir(config);
    let me = euid();
    ancestors_hold(&root, me)?;
    for dir in [root.clone(), root.join("services"), root.join("nodes")] {
        let meta = match std::fs::symlink_metadata(&dir) {
            Ok(m) => m,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(refuse(&dir, e.to_string())),
        };
        if !meta.is_dir() {
            return Err(refuse(&dir, "is not a folder".into()));
        }
        if meta.uid() != me {
            return Err(refuse(
                &dir,
                format!(
                    "belongs to uid {}, not to this daemon's uid {me}: another user could create its services first",
                    meta.uid()
                ),
            ));
        }
        if meta.mode() & 0o022 != 0 {
            return Err(refuse(
                &dir,
                format!(
                    "mode {:o} lets others write it: another user could create its services first",
                    meta.mode() & 0o7777
                ),
            ));
        }
    }
    let services = root.join("services");
    if let Ok(entries) = std::fs::read_dir(&services) {
        for entry in entries.take(FILES_CHECKED).flatten() {
            if let Ok(meta) = entry.metadata()
                && meta.uid() != me
            {
                return Err(refuse(
                    &entry.path(),
                    format!(
                        "belongs to uid {}, not to this daemon's uid {me}: a service another user created",
                        meta.uid()
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Refuses a root that another user could replace: a folder above it
/// that belongs to another user (root aside), or that others may write
/// without the sticky bit (which `/tmp` has: there only a file's owner may
/// rename or remove it). Whoever can rename the root can put a folder of
/// their own in its place, with a stop socket of their own that answers a
/// disarm "accepted" while the daemon goes on driving.
fn ancestors_hold(root: &Path, me: u32) -> Result<(), String> {
    for dir in root.ancestors().skip(1) {
        let Ok(meta) = std::fs::metadata(dir) else {
            continue;
        };
        let sticky = meta.mode() & 0o1000 != 0;
        let why = if meta.uid() != 0 && meta.uid() != me {
            format!(
                "belongs to uid {}, neither this daemon's uid {me} nor root's",
                meta.uid()
            )
        } else if meta.mode() & 0o022 != 0 && !sticky {
            format!(
                "mode {:o} lets others write it without the sticky bit",
                meta.mode() & 0o7777
            )
        } else {
            continue;
        };
        return Err(refuse(
            root,
            format!(
                "the folder above it, {}, {why}: another user could rename the root and put one of theirs in its place",
                dir.display()
            ),
        ));
    }
    Ok(())
}

/// What to tell a user whose iceoryx2 node could not be created, from
/// iceoryx2's `reason`: the root's owner and mode when this process cannot
/// use it.
pub fn explain(config: &IpcConfig, reason: &str) -> String {
    let root = root_dir(config);
    let Ok(meta) = std::fs::metadata(&root) else {
        return format!("{reason} (iceoryx2 root {}, [ipc] root)", root.display());
    };
    let c_root = std::ffi::CString::new(root.as_os_str().as_encoded_bytes()).unwrap_or_default();
    // SAFETY: access(2) on a NUL-terminated path.
    let usable =
        unsafe { libc::access(c_root.as_ptr(), libc::R_OK | libc::W_OK | libc::X_OK) } == 0;
    if usable {
        return format!("{reason} (iceoryx2 root {}, [ipc] root)", root.display());
    }
    format!(
        "permission denied on the iceoryx2 root {} (owner uid {}, mode {:o}): the daemon's services are open to its own user only (iceoryx2 makes them owner-only); run this as that user (e.g. sudo -u daqd), or point [ipc] root (or --config) at a root of yours",
        root.display(),
        meta.uid(),
        meta.mode() & 0o7777
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn the_default_root_is_this_users_and_a_configured_one_is_taken_as_given() {
        let me = IpcConfig::default();
        assert_eq!(
            root_dir(&me),
            PathBuf::from(format!("/tmp/iceoryx2-{}", euid()))
        );
        let other = IpcConfig {
            root: "/run/daqd/iceoryx2".into(),
            ..IpcConfig::default()
        };
        assert_eq!(root_dir(&other), PathBuf::from("/run/daqd/iceoryx2"));
    }

    #[test]
    fn a_root_others_may_write_is_refused_and_ones_own_is_trusted() {
        let dir = std::env::temp_dir().join(format!("daq-root-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("services")).unwrap();
        let config = IpcConfig {
            root: dir.display().to_string(),
            ..IpcConfig::default()
        };
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o750)).unwrap();
        std::fs::set_permissions(dir.join("services"), std::fs::Permissions::from_mode(0o750))
            .unwrap();
        assert_eq!(trust(&config), Ok(()));
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = trust(&config).unwrap_err();
        assert!(e.contains("mode 777 lets others write it"), "{e}");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o750)).unwrap();
        std::fs::set_permissions(dir.join("services"), std::fs::Permissions::from_mode(0o770))
            .unwrap();
        let e = trust(&config).unwrap_err();
        assert!(e.contains("services: mode 770"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_root_under_a_folder_others_may_write_without_the_sticky_bit_is_refused() {
        let parent = std::env::temp_dir().join(format!("daq-root-parent-{}", std::process::id()));
        let root = parent.join("r");
        std::fs::create_dir_all(&root).unwrap();
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o750)).unwrap();
        let config = IpcConfig {
            root: root.display().to_string(),
            ..IpcConfig::default()
        };
        std::fs::set_permissions(&parent, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = trust(&config).unwrap_err();
        assert!(
            e.contains(&format!(
                "the folder above it, {}, mode 777 lets others write it without the sticky bit",
                parent.display()
            )),
            "{e}"
        );
        // With the sticky bit (as /tmp has it) no other user may rename it.
        std::fs::set_permissions(&parent, std::fs::Permissions::from_mode(0o1777)).unwrap();
        assert_eq!(trust(&config), Ok(()));
        let _ = std::fs::remove_dir_all(&parent);
    }
}
