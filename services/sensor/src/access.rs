//! Permission to open the sensor's device nodes (the camera, the MCU's serial port).
//!
//! A device the stage's user may not open is a setup fault, not a run-time one: restarting the
//! sensor cannot grant the permission, so the sensor says which device and which group, and
//! exits as a configuration error (the supervisor then stops instead of restart-looping to the
//! restart-intensity limit). The shipped systemd unit puts its user in the groups
//! (`SupplementaryGroups=`), and `deploy/99-hawkeye.rules` gives the devices those groups.

use std::io::ErrorKind;
use std::path::{Path, PathBuf};

/// Group that owns V4L2 camera nodes (`/dev/video*`) on Debian, Ubuntu, Fedora and Arch.
pub const CAMERA_GROUP: &str = "video";
/// Group that owns USB serial nodes (`/dev/ttyACM*`, `/dev/ttyUSB*`) on Debian, Ubuntu and
/// Fedora (Arch's is `uucp`; the device's own group is named when it can be read).
pub const SERIAL_GROUP: &str = "dialout";

/// The stage's user may not open a device.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "permission denied opening {what} {path} ({owner}): add the user {user} to group {group} \
     (`sudo usermod -aG {group} {user}`, then log in again; the shipped systemd unit does it \
     with SupplementaryGroups=) and give the device that group (deploy/99-hawkeye.rules)"
)]
pub struct DeviceAccessError {
    /// What the device is for ("camera device", "MCU serial device").
    pub what: &'static str,
    /// The device node.
    pub path: PathBuf,
    /// The group to join: the device's own group, or the conventional one when the device
    /// belongs to root or its owner cannot be read.
    pub group: String,
    /// Owner, group and mode of the device as `ls -l` would show them, or "owner unknown".
    pub owner: String,
    /// The user the stage runs as.
    pub user: String,
}

/// The error for a failed open of `path` with `kind`: `Some` for
/// [`ErrorKind::PermissionDenied`] (EACCES, EPERM), naming the device, the group to join
/// (`default_group` unless the device has a group of its own other than root) and the user;
/// `None` for any other failure, which the caller reports as before.
pub fn access_error(
    kind: ErrorKind,
    what: &'static str,
    path: &Path,
    default_group: &str,
) -> Option<DeviceAccessError> {
    if kind != ErrorKind::PermissionDenied {
        return None;
    }
    let meta = device_owner(path);
    let group = meta
        .as_ref()
        .and_then(|o| o.group.clone())
        .filter(|g| g != "root")
        .unwrap_or_else(|| default_group.to_string());
    let owner = meta.map_or_else(|| "owner unknown".to_string(), |o| o.describe);
    let uid = nix::unistd::geteuid();
    let user = nix::unistd::User::from_uid(uid)
        .ok()
        .flatten()
        .map_or_else(|| format!("uid {uid}"), |u| u.name);
    Some(DeviceAccessError {
        what,
        path: path.to_path_buf(),
        group,
        owner,
        user,
    })
}

/// Checks that the stage may read and write `path` (access(2) with R_OK | W_OK: nothing is
/// opened, so a serial line's DTR is not toggled). A device that does not exist passes: the
/// caller reports a missing device itself (the camera) or waits for it to appear (the MCU).
///
/// # Errors
/// [`DeviceAccessError`] when permission is denied.
pub fn check_access(
    what: &'static str,
    path: &Path,
    default_group: &str,
) -> Result<(), DeviceAccessError> {
    use nix::unistd::AccessFlags;
    match nix::unistd::access(path, AccessFlags::R_OK | AccessFlags::W_OK) {
        Ok(()) => Ok(()),
        Err(errno) => {
            let kind = std::io::Error::from(errno).kind();
            access_error(kind, what, path, default_group).map_or(Ok(()), Err)
        }
    }
}

/// Owner of a device node as `ls -l` shows it.
struct Owner {
    group: Option<String>,
    describe: String,
}

fn device_owner(path: &Path) -> Option<Owner> {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::metadata(path).ok()?;
    let user = nix::unistd::User::from_uid(m.uid().into())
        .ok()
        .flatten()
        .map_or_else(|| m.uid().to_string(), |u| u.name);
    let group = nix::unistd::Group::from_gid(m.gid().into())
        .ok()
        .flatten()
        .map(|g| g.name);
    let group_shown = group.clone().unwrap_or_else(|| m.gid().to_string());
    Some(Owner {
        group,
        describe: format!("{user}:{group_shown}, mode {:04o}", m.mode() & 0o7777),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_open_names_the_device_the_group_and_the_fix() {
        let err = access_error(
            ErrorKind::PermissionDenied,
            "camera device",
            Path::new("/dev/video-hawkeye-missing"),
            CAMERA_GROUP,
        )
        .expect("permission denied maps to the access error");
        // The device cannot be read: the conventional group is named.
        assert_eq!(err.group, "video");
        assert_eq!(err.owner, "owner unknown");
        let msg = err.to_string();
        for part in [
            "/dev/video-hawkeye-missing",
            "camera device",
            "group video",
            "usermod -aG video",
            "99-hawkeye.rules",
        ] {
            assert!(msg.contains(part), "{part:?} not in {msg}");
        }
    }

    #[test]
    fn other_open_failures_are_not_access_errors() {
        for kind in [ErrorKind::NotFound, ErrorKind::Other, ErrorKind::TimedOut] {
            assert_eq!(
                access_error(
                    kind,
                    "MCU serial device",
                    Path::new("/dev/ttyACM0"),
                    "dialout"
                ),
                None
            );
        }
    }

    #[test]
    fn a_device_of_root_names_the_conventional_group_and_one_with_its_own_group_that() {
        // /dev/null is root:root on every Linux; a temp file has the user's own group.
        let err = access_error(
            ErrorKind::PermissionDenied,
            "MCU serial device",
            Path::new("/dev/null"),
            SERIAL_GROUP,
        )
        .unwrap();
        assert_eq!(err.group, "dialout");
        assert!(
            err.owner.starts_with("root:root, mode 0666"),
            "{}",
            err.owner
        );
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("ttyFAKE");
        std::fs::write(&file, b"").unwrap();
        use std::os::unix::fs::MetadataExt;
        let gid = std::fs::metadata(&file).unwrap().gid();
        let own = nix::unistd::Group::from_gid(gid.into())
            .unwrap()
            .map(|g| g.name);
        let err = access_error(
            ErrorKind::PermissionDenied,
            "MCU serial device",
            &file,
            "dialout",
        )
        .unwrap();
        match own.filter(|g| g != "root") {
            Some(g) => assert_eq!(err.group, g),
            None => assert_eq!(err.group, "dialout"),
        }
    }

    #[test]
    fn a_device_that_is_missing_or_readable_passes_the_check() {
        assert_eq!(
            check_access(
                "camera device",
                Path::new("/dev/video-hawkeye-missing"),
                "video"
            ),
            Ok(())
        );
        assert_eq!(
            check_access("MCU serial device", Path::new("/dev/null"), "dialout"),
            Ok(())
        );
    }

    #[test]
    fn a_device_without_permission_is_refused_unless_running_as_root() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("video-locked");
        std::fs::write(&file, b"").unwrap();
        std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o000)).unwrap();
        let result = check_access("camera device", &file, CAMERA_GROUP);
        if nix::unistd::geteuid().is_root() {
            // Root passes access(2) whatever the mode: the check cannot be exercised here, and
            // the mapping it relies on is covered by the tests above.
            eprintln!("running as root: mode 0000 does not deny access; checked the mapping only");
            assert_eq!(result, Ok(()));
        } else {
            let err = result.expect_err("mode 0000 denies access");
            assert_eq!(err.path, file);
            assert!(err.owner.ends_with("mode 0000"), "{}", err.owner);
            assert!(err.to_string().contains("video-locked"), "{err}");
        }
    }
}
