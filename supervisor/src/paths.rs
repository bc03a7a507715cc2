//! Where a running instance keeps its control socket: `/tmp/hawkeye/<instance>/` (mode 0700,
//! owned by the user who runs it; `/tmp/hawkeye` itself is world-writable and sticky like /tmp).

use anyhow::{Context, Result};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::PathBuf;

/// Base directory of all instances.
pub fn base_dir() -> PathBuf {
    std::env::var_os("HAWKEYE_RUNTIME_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/hawkeye"))
}

/// Directory of one instance.
pub fn instance_dir(instance: &str) -> PathBuf {
    base_dir().join(instance)
}

/// Control socket of one instance.
pub fn control_socket(instance: &str) -> PathBuf {
    instance_dir(instance).join("control.sock")
}

/// Writes `cfg` as `config.toml` into the instance directory `dir`, readable by the owner only
/// (the stages and `restart` read the configuration in effect from there); returns its path.
pub fn write_instance_config(
    dir: &std::path::Path,
    cfg: &hawkeye_shared::Config,
) -> Result<PathBuf> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let path = dir.join("config.toml");
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&path)
        .with_context(|| format!("writing {}", path.display()))?;
    f.write_all(cfg.to_toml().as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Creates the instance directory with mode 0700 (the base with 01777 if new).
pub fn create_instance_dir(instance: &str) -> Result<PathBuf> {
    let base = base_dir();
    if !base.exists() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .create(&base)
            .with_context(|| format!("creating {}", base.display()))?;
        let _ = std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o1777));
    }
    let dir = instance_dir(instance);
    if !dir.exists() {
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&dir)
            .with_context(|| format!("creating {}", dir.display()))?;
    }
    let meta = std::fs::metadata(&dir)?;
    let me = nix::unistd::geteuid().as_raw();
    if meta.uid() != me {
        anyhow::bail!(
            "instance {instance:?} belongs to uid {} (you are uid {me}); only that user may run or control it — pick another --instance",
            meta.uid()
        );
    }
    Ok(dir)
}

/// Owner uid of an instance directory, if it exists.
pub fn instance_owner(instance: &str) -> Option<u32> {
    std::fs::metadata(instance_dir(instance))
        .ok()
        .map(|m| m.uid())
}
