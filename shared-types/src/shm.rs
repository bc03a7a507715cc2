//! The space behind iceoryx2's shared memory: how much /dev/shm has left, and reserving a
//! process's sample pools there up front.
//!
//! iceoryx2 sizes a pool with `ftruncate` and leaves its pages to be allocated on first write.
//! A pool page first used mid-match (a recorder attaching makes the sensor cycle one more
//! frame) then costs a page fault, and with /dev/shm full it is a SIGBUS that kills the stage
//! with no message. [`prefault_segments`] allocates and maps every page at start-up instead:
//! a full /dev/shm is then a start-up error that names the space, and the resident set does
//! not step up later as the pool is first used.

use std::os::fd::AsRawFd;
use std::time::Duration;

/// The file prefix of an instance in /dev/shm and /tmp/iceoryx2.
pub fn instance_prefix(instance: &str) -> String {
    format!("hawkeye_{instance}_")
}

/// /dev/shm could not give a process what it needs.
#[derive(Debug, thiserror::Error)]
#[error("cannot create {what}: {reason}")]
pub struct ShmError {
    /// What was being reserved.
    pub what: String,
    /// Why not, with [`shm_space_note`] when /dev/shm is nearly full.
    pub reason: String,
}

fn shm_err(what: impl Into<String>, reason: impl std::fmt::Display) -> ShmError {
    ShmError {
        what: what.into(),
        reason: format!("{reason}{}", shm_space_note()),
    }
}

/// An empty file of an instance older than this was abandoned by a process killed between
/// creating it and sizing it (the two calls are microseconds apart).
pub const ABANDONED_AFTER: Duration = Duration::from_secs(1);

/// Removes the empty files of `instance` in /dev/shm last changed more than `min_age` ago,
/// returning their names.
///
/// iceoryx2 0.10 creates a segment with `shm_open` and sizes it with `ftruncate` after; a
/// process killed between the two (a stage in a crash loop, killed as soon as it starts)
/// leaves a file of size 0, and every later `open` of it, the stale-resource clean-up of dead
/// nodes included, waits for it to grow, forever (`posix_shared_memory::open_impl` retries
/// `MappingSizeIsZero` without its timeout). One such file wedged every stage that connected
/// to its service and the supervisor's own clean-up. Removing it lets them all go on.
pub fn remove_abandoned_empty_files(instance: &str, min_age: Duration) -> Vec<String> {
    let prefix = instance_prefix(instance);
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for e in dir.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !name.starts_with(&prefix) {
            continue;
        }
        let Ok(meta) = e.metadata() else { continue };
        let old = meta
            .modified()
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age > min_age);
        if meta.len() == 0 && old && std::fs::remove_file(e.path()).is_ok() {
            removed.push(name);
        }
    }
    removed
}

/// Free space in /dev/shm below which a failed creation names it, bytes: a little more than
/// one publisher of 1440×1080×3 frames needs (7 chunks of 4.7 MB).
pub const SHM_LOW_BYTES: u64 = 64 << 20;

/// Free and total bytes of the filesystem at /dev/shm (where iceoryx2 keeps its segments);
/// None where it cannot be read.
pub fn shm_space() -> Option<(u64, u64)> {
    let st = nix::sys::statvfs::statvfs("/dev/shm").ok()?;
    let frag = st.fragment_size() as u64;
    Some((
        st.blocks_available() as u64 * frag,
        st.blocks() as u64 * frag,
    ))
}

/// A sentence for an error message when /dev/shm has less than [`SHM_LOW_BYTES`] free
/// (empty otherwise): a stage that cannot create its segments there cannot start, and
/// iceoryx2's own reason does not say why.
pub fn shm_space_note() -> String {
    match shm_space() {
        Some((free, total)) if free < SHM_LOW_BYTES => format!(
            "; /dev/shm has only {:.1} MB free of {:.0} MB, which is likely why: remove what \
             other programs left there (`ls -lS /dev/shm`), or make it larger (`mount -o \
             remount,size=1G /dev/shm`; in Docker `--shm-size=1g`); a pipeline of 1440×1080 \
             colour frames needs about 40 MB",
            free as f64 / 1e6,
            total as f64 / 1e6
        ),
        _ => String::new(),
    }
}

/// One shared mapping of this process, as /proc/self/maps lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SharedMapping {
    /// First address.
    pub start: usize,
    /// One past the last address.
    pub end: usize,
    /// Offset of `start` in the file, bytes.
    pub offset: u64,
    /// Mapped writable.
    pub writable: bool,
    /// The file.
    pub path: String,
}

/// The shared mappings of /dev/shm files starting with `prefix` in `maps` (the text of
/// /proc/PID/maps).
pub fn shm_mappings(maps: &str, prefix: &str) -> Vec<SharedMapping> {
    let want = format!("/dev/shm/{prefix}");
    maps.lines()
        .filter_map(|line| {
            let mut f = line.split_whitespace();
            let (range, perms, offset) = (f.next()?, f.next()?, f.next()?);
            let path = f.nth(2)?;
            if !path.starts_with(&want) || perms.as_bytes().get(3) != Some(&b's') {
                return None;
            }
            let (a, b) = range.split_once('-')?;
            Some(SharedMapping {
                start: usize::from_str_radix(a, 16).ok()?,
                end: usize::from_str_radix(b, 16).ok()?,
                offset: u64::from_str_radix(offset, 16).ok()?,
                writable: perms.as_bytes().get(1) == Some(&b'w'),
                path: path.to_string(),
            })
        })
        .collect()
}

/// What [`prefault_segments`] reserved.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Prefaulted {
    /// Mappings reserved.
    pub segments: usize,
    /// Their bytes.
    pub bytes: u64,
    /// False where the kernel cannot populate a mapping (before Linux 5.14): the pages are
    /// allocated in /dev/shm but first touched on use.
    pub mapped: bool,
}

/// Allocates in /dev/shm (`posix_fallocate`) and maps into this process
/// (`MADV_POPULATE_WRITE`) every page of the writable shared mappings of `instance`'s files:
/// its publishers' sample pools and its connections. Neither changes what the pages hold.
/// Call it once the stage's ports exist.
///
/// # Errors
/// [`ShmError`] naming the segment and, when that is why, /dev/shm's free space: the stage
/// cannot run without the room its pools need.
pub fn prefault_segments(instance: &str) -> Result<Prefaulted, ShmError> {
    let maps = std::fs::read_to_string("/proc/self/maps")
        .map_err(|e| shm_err("a view of this process's mappings", e))?;
    let mut done = Prefaulted {
        mapped: true,
        ..Prefaulted::default()
    };
    for m in shm_mappings(&maps, &instance_prefix(instance)) {
        if !m.writable {
            continue;
        }
        let len = m.end - m.start;
        let what = || {
            let name = m.path.rsplit('/').next().unwrap_or(&m.path);
            format!("room in /dev/shm for {name} ({:.1} MB)", len as f64 / 1e6)
        };
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&m.path)
            .map_err(|e| shm_err(what(), e))?;
        nix::fcntl::posix_fallocate(file.as_raw_fd(), m.offset as i64, len as i64)
            .map_err(|e| shm_err(what(), e.desc()))?;
        // SAFETY: [start, end) is one whole mapping of this process, as /proc/self/maps listed
        // it a moment ago, and iceoryx2 unmaps a port's segments only when the port is dropped,
        // which the caller's ports are not during this call. MADV_POPULATE_WRITE only faults the
        // pages in (writable, as mapped); it does not change their contents.
        let rc = unsafe {
            nix::libc::madvise(
                m.start as *mut nix::libc::c_void,
                len,
                nix::libc::MADV_POPULATE_WRITE,
            )
        };
        if rc != 0 {
            match nix::errno::Errno::last() {
                nix::errno::Errno::EINVAL => done.mapped = false,
                e => return Err(shm_err(what(), e.desc())),
            }
        }
        done.segments += 1;
        done.bytes += len as u64;
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_an_instances_old_empty_files_are_removed() {
        let instance = format!("abandon{}", std::process::id());
        let p = |n: &str| format!("/dev/shm/{}{n}", instance_prefix(&instance));
        let old = std::time::SystemTime::now() - Duration::from_secs(5);
        let make = |n: &str, bytes: &[u8], at: Option<std::time::SystemTime>| {
            let f = std::fs::File::create(p(n)).unwrap();
            std::io::Write::write_all(&mut &f, bytes).unwrap();
            if let Some(t) = at {
                f.set_modified(t).unwrap();
            }
        };
        make("a.connection", b"", Some(old));
        make("b.connection", b"", None);
        make("c.data", b"x", Some(old));
        let other = format!("/dev/shm/{}d.connection", instance_prefix("someoneelse"));
        std::fs::File::create(&other)
            .unwrap()
            .set_modified(old)
            .unwrap();
        let removed = remove_abandoned_empty_files(&instance, ABANDONED_AFTER);
        let left = |n: &str| std::path::Path::new(&p(n)).exists();
        let other_left = std::path::Path::new(&other).exists();
        for n in ["a.connection", "b.connection", "c.data"] {
            let _ = std::fs::remove_file(p(n));
        }
        let _ = std::fs::remove_file(&other);
        assert_eq!(
            removed,
            [format!("{}a.connection", instance_prefix(&instance))]
        );
        assert!(!left("a.connection") && other_left);
    }

    #[test]
    fn the_instances_shared_mappings_are_found() {
        let maps = "\
7f7d7eeda000-7f7d80e00000 rw-s 00000000 00:1a 123 /dev/shm/hawkeye_t1_ab_1.data
7f7d81007000-7f7d81011000 r--s 00001000 00:1a 124 /dev/shm/hawkeye_t1_ab_2.data
7f7d81011000-7f7d81013000 rw-p 00000000 00:1a 125 /dev/shm/hawkeye_t1_ab_3.data
7f7d81013000-7f7d81017000 rw-s 00000000 00:1a 126 /dev/shm/hawkeye_t10_ab_4.data
7f7d81017000-7f7d81019000 rw-s 00000000 00:1a 127 /usr/lib/libfoo.so
7f7d8101a000-7f7d8101b000 rw-p 00000000 00:00 0
";
        let found = shm_mappings(maps, "hawkeye_t1_");
        assert_eq!(
            found,
            [
                SharedMapping {
                    start: 0x7f7d7eeda000,
                    end: 0x7f7d80e00000,
                    offset: 0,
                    writable: true,
                    path: "/dev/shm/hawkeye_t1_ab_1.data".into(),
                },
                SharedMapping {
                    start: 0x7f7d81007000,
                    end: 0x7f7d81011000,
                    offset: 0x1000,
                    writable: false,
                    path: "/dev/shm/hawkeye_t1_ab_2.data".into(),
                },
            ]
        );
    }

    /// Resident bytes of the mapping that starts at `start`, from /proc/self/smaps.
    fn resident(start: usize) -> u64 {
        let smaps = std::fs::read_to_string("/proc/self/smaps").unwrap();
        let head = format!("{start:x}-");
        let mut lines = smaps.lines().skip_while(|l| !l.starts_with(&head));
        lines.next().expect("the mapping is gone");
        let kb: u64 = lines
            .find_map(|l| l.strip_prefix("Rss:"))
            .unwrap()
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .unwrap();
        kb * 1024
    }

    /// A real pool: after the call every page of this process's frame pool is resident and
    /// allocated in /dev/shm, before a single sample was sent.
    #[test]
    fn a_publishers_pool_is_resident_before_its_first_sample() {
        let instance = format!("prefault{}", std::process::id());
        let node = crate::services::create_node(&instance, "prefault-test").unwrap();
        let frames = crate::services::frame_service(&node).unwrap();
        let publisher = crate::services::frame_publisher(&frames, 4 << 20).unwrap();
        let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
        let pool = shm_mappings(&maps, &instance_prefix(&instance))
            .into_iter()
            .filter(|m| m.writable)
            .max_by_key(|m| m.end - m.start)
            .unwrap();
        let size = (pool.end - pool.start) as u64;
        assert!(size >= 5 * (4 << 20), "{pool:?}");
        assert!(resident(pool.start) < size / 2, "already resident");
        let done = prefault_segments(&instance).unwrap();
        assert!(done.bytes >= size && done.segments >= 1, "{done:?}");
        if done.mapped {
            assert_eq!(resident(pool.start), size);
        }
        drop(publisher);
        drop(frames);
        drop(node);
        crate::services::remove_shm_if_unused(&instance);
    }
}
