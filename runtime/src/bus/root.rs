//! Where a robot's iceoryx2 files live: the root directory (`PIONEER_IOX2_ROOT`), checked for
//! this user and made with its permissions, and the robot's own node directory.

use iceoryx2::prelude::*;

use super::BusError;

/// The environment variable that moves iceoryx2's root directory (default `/tmp/iceoryx2`).
/// Every process of a system must see the same one.
pub const ROOT_ENV: &str = "PIONEER_IOX2_ROOT";

/// The iceoryx2 root directory the processes use: `$PIONEER_IOX2_ROOT`, else iceoryx2's
/// default.
pub fn root_dir() -> std::path::PathBuf {
    match std::env::var_os(ROOT_ENV).filter(|v| !v.is_empty()) {
        Some(v) => v.into(),
        None => Config::default().global.root_path().to_string().into(),
    }
}

/// The iceoryx2 configuration of `robot`'s processes: the root directory of [`root_dir`],
/// checked (created if missing, with this user's permissions; a clear error when this user
/// cannot write it), and a node directory of the robot's own (`nodes/<robot>`), so that the
/// janitor and the role checks list this robot's nodes only: the cost of a scan does not grow
/// with the number of robots on the host.
pub(super) fn config_for(robot: &str) -> Result<Config, BusError> {
    use iceoryx2_bb_system_types::path::Path as IoxPath;
    let root = root_dir();
    let dir = root.display().to_string().trim_end_matches('/').to_string();
    let root_err = |why: String| BusError::Root { dir: dir.clone(), why };
    if !root.is_absolute() {
        return Err(root_err(format!("not an absolute path; set {ROOT_ENV} to an absolute path")));
    }
    // each level: used if this user may write it, made (with this user's permissions) if missing
    for d in [root.clone(), root.join("nodes"), root.join("nodes").join(robot)] {
        match std::fs::metadata(&d) {
            Ok(m) => {
                let c = std::ffi::CString::new(d.as_os_str().as_encoded_bytes())
                    .map_err(|_| root_err("contains a NUL".into()))?;
                // SAFETY: access reads a NUL-terminated path.
                if unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } != 0 {
                    use std::os::unix::fs::MetadataExt;
                    // SAFETY: geteuid has no preconditions.
                    let me = unsafe { libc::geteuid() };
                    let (owner, mode) = (m.uid(), m.mode() & 0o7777);
                    let what = d.display();
                    return Err(root_err(format!(
                        "{what} is not writable by uid {me} (owner uid {owner}, mode {mode:o}); set {ROOT_ENV} to a \
                         directory this user may write (the units use /run/pioneer/iceoryx2), or remove the stale \
                         one (`sudo rm -r {what}`) so that it is made again with this user's permissions"
                    )));
                }
            }
            Err(_) => std::fs::create_dir(&d).or_else(|e| if d.is_dir() { Ok(()) } else { Err(e) }).map_err(|e| {
                // the remedy is the parent's: nothing stale to remove
                let parent = d.parent().map_or(String::from("/"), |p| p.display().to_string());
                let why =
                    if std::path::Path::new(&parent).is_dir() { "is not writable by this user" } else { "is missing" };
                root_err(format!(
                    "cannot create {}: {e}: its parent {parent} {why}; make {parent} for this user (the units' \
                     RuntimeDirectory=pioneer makes /run/pioneer) or set {ROOT_ENV} to a directory this user may write",
                    d.display()
                ))
            })?,
        }
    }
    others_bus(&root.join("nodes").join(robot)).map_err(root_err)?;
    let mut config = Config::default();
    let path = |p: &str| IoxPath::new(p.as_bytes()).map_err(|e| root_err(format!("not usable by iceoryx2: {e:?}")));
    config.global.set_root_path(&path(&dir)?);
    config.global.node.directory = path(&format!("nodes/{robot}"))?;
    // a peer's segment this user may not map must not hold a loop for iceoryx2's 1 s
    config.global.creation_timeout = super::degraded::PORT_SETUP_TIMEOUT;
    Ok(config)
}

/// Refuses a robot's bus that another user's processes made: iceoryx2 0.10 makes every segment
/// its owner's alone (its one alternative, the `dev_permissions` feature, opens them to every
/// user), so a process of another user could connect to none of them, and would only wait for
/// its ports. Refused before any port is touched, naming the directory, its owner, group and
/// mode, the user this process runs as, and the fix.
fn others_bus(nodes: &std::path::Path) -> Result<(), String> {
    use std::os::unix::fs::MetadataExt;
    let Ok(m) = std::fs::metadata(nodes) else { return Ok(()) };
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    if m.uid() == me {
        return Ok(());
    }
    let (owner, group) = (super::degraded::user_name(m.uid()), m.gid());
    Err(format!(
        "{} belongs to uid {} ({owner}, group {group}, mode {:o}) and this process runs as uid {me} ({}): the \
         robot's processes share their segments with their own user only; run this as {owner} (`sudo -u {owner} \
         ...` with the same {ROOT_ENV}), or, if none of its processes runs any more, remove the directory",
        nodes.display(),
        m.uid(),
        m.mode() & 0o7777,
        super::degraded::user_name(me),
    ))
}
