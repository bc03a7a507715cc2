//! A full /dev/shm, safely: the soak runs in its own mount namespace with a small private
//! tmpfs on /dev/shm ([`reexec_in_private_shm`]), so filling it ([`ShmFill`]) starves only
//! the soaked pipeline, never the machine's other programs (a real /dev/shm is sized at half
//! the RAM: filling that would push the whole machine into swap or the OOM killer).

use std::fs::File;
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::process::{Command, ExitStatus, Stdio};

/// Set (to the size in MB) in a soak re-executed inside its private /dev/shm.
pub const PRIVATE_SHM_ENV: &str = "HAWKEYE_SOAK_PRIVATE_SHM_MB";

/// The soak's private /dev/shm size, MB, when it runs in one (the environment says so).
pub fn private_shm_mb() -> Option<u64> {
    std::env::var(PRIVATE_SHM_ENV).ok()?.parse().ok()
}

/// The ways `unshare` (util-linux) is tried, in order: a plain mount namespace (root or
/// CAP_SYS_ADMIN), then one inside a user namespace (an unprivileged user, where the kernel
/// allows those).
const UNSHARE_WAYS: [&[&str]; 2] = [
    &["--mount", "--propagation", "private"],
    &[
        "--user",
        "--map-root-user",
        "--mount",
        "--propagation",
        "private",
    ],
];

/// The shell line run inside the namespace: the tmpfs, then the soak itself (`"$0" "$@"`).
fn mount_then_exec(mb: u64) -> String {
    format!("mount -t tmpfs -o size={mb}m,mode=1777 hawkeye-soak /dev/shm && exec \"$0\" \"$@\"")
}

/// Runs `exe args` again inside a new mount namespace whose /dev/shm is a private tmpfs of
/// `mb` MB, with [`PRIVATE_SHM_ENV`] set, and waits for it: Ok(status) of that run, or
/// Err(why) when no way of [`UNSHARE_WAYS`] is allowed here (the caller then soaks on the
/// machine's /dev/shm and leaves the full-shm fault out).
pub fn reexec_in_private_shm(
    mb: u64,
    exe: &std::path::Path,
    args: &[std::ffi::OsString],
) -> Result<ExitStatus, String> {
    let mut refused = Vec::new();
    for way in UNSHARE_WAYS {
        // A probe first: a failed namespace or mount and a soak that exits 1 look the same.
        let probe = Command::new("unshare")
            .args(way)
            .args([
                "--",
                "sh",
                "-c",
                "mount -t tmpfs -o size=1m hawkeye-probe /dev/shm",
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .output();
        match probe {
            Ok(o) if o.status.success() => {
                return Command::new("unshare")
                    .args(way)
                    .args(["--", "sh", "-c", &mount_then_exec(mb)])
                    .arg(exe)
                    .args(args)
                    .env(PRIVATE_SHM_ENV, mb.to_string())
                    .status()
                    .map_err(|e| format!("unshare {}: {e}", way.join(" ")));
            }
            Ok(o) => refused.push(format!(
                "unshare {}: {}",
                way.join(" "),
                String::from_utf8_lossy(&o.stderr).trim()
            )),
            Err(e) => refused.push(format!("unshare (util-linux): {e}")),
        }
    }
    Err(refused.join("; "))
}

/// A file taking every free byte of /dev/shm until dropped.
#[derive(Debug)]
pub struct ShmFill {
    path: PathBuf,
    /// Bytes it holds.
    pub bytes: u64,
}

impl ShmFill {
    /// Fills /dev/shm: `posix_fallocate` in 1 MiB, then 4 KiB steps until the filesystem has
    /// no more (tmpfs allocates the pages then, so the space is really gone, unlike a sparse
    /// `set_len`).
    pub fn all() -> std::io::Result<ShmFill> {
        let path = PathBuf::from(format!("/dev/shm/hawkeye-soak-fill-{}", std::process::id()));
        let file = File::create(&path)?;
        let mut fill = ShmFill { path, bytes: 0 };
        for step in [1u64 << 20, 4096] {
            loop {
                let at = fill.bytes as nix::libc::off_t;
                match nix::fcntl::posix_fallocate(file.as_raw_fd(), at, step as nix::libc::off_t) {
                    Ok(()) => fill.bytes += step,
                    Err(nix::errno::Errno::ENOSPC) => break,
                    Err(e) => return Err(std::io::Error::from(e)),
                }
            }
        }
        Ok(fill)
    }
}

impl Drop for ShmFill {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_namespace_line_mounts_then_runs_the_soak_itself() {
        assert_eq!(
            mount_then_exec(256),
            "mount -t tmpfs -o size=256m,mode=1777 hawkeye-soak /dev/shm && exec \"$0\" \"$@\""
        );
    }

    /// Fills a private 8 MB /dev/shm in a mount namespace of its own (a child `unshare`, so
    /// this test process's /dev/shm is untouched): once full, not one more page fits; once
    /// dropped, the space is back.
    #[test]
    fn a_fill_takes_every_free_byte_and_gives_it_back() {
        let Ok(exe) = std::env::current_exe() else {
            return;
        };
        let me = "soak::shm::tests::fill_in_private_shm";
        match reexec_in_private_shm(8, &exe, &[me.into(), "--exact".into(), "--ignored".into()]) {
            Ok(status) => assert!(status.success(), "the fill check failed: {status}"),
            Err(why) => eprintln!("no private /dev/shm here, fill not checked: {why}"),
        }
    }

    #[test]
    #[ignore = "run by a_fill_takes_every_free_byte_and_gives_it_back inside a private /dev/shm"]
    fn fill_in_private_shm() {
        assert_eq!(private_shm_mb(), Some(8), "not inside the private /dev/shm");
        let space = || hawkeye_shared::shm::shm_space().unwrap();
        let (free, total) = space();
        assert!(total <= 8 << 20 && free > 4 << 20, "{free} of {total}");
        let fill = ShmFill::all().unwrap();
        assert!(fill.bytes + (64 << 10) >= free, "{} of {free}", fill.bytes);
        assert!(space().0 < 4096, "{} bytes still free", space().0);
        let more = File::create("/dev/shm/one-more").unwrap();
        let err = nix::fcntl::posix_fallocate(more.as_raw_fd(), 0, 4096).unwrap_err();
        assert_eq!(err, nix::errno::Errno::ENOSPC);
        let _ = std::fs::remove_file("/dev/shm/one-more");
        drop(fill);
        assert!(
            space().0 + (64 << 10) >= free,
            "the space did not come back"
        );
    }
}
