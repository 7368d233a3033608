//! The documented install: `deploy/install.sh` into a temporary root (DESTDIR) puts the
//! binaries, the four units, the scenario and the environment files in place, keeps existing
//! configuration, and follows `--prefix`; the installed units verify; and their ExecStart lines,
//! run as a non-root user (nobody) with the installed environment file against the firmware
//! emulator over TCP, drive the robot, record it, append to the controller's log across a
//! restart, record it all, and stop cleanly.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use system_tests::{bin, robot_id, workspace_root, Csv, Proc, TempDir};

const S: Duration = Duration::from_secs(1);

fn install(args: &[&str]) -> std::process::Output {
    let from = bin("controller").parent().unwrap().to_path_buf();
    Command::new("sh")
        .arg(workspace_root().join("deploy/install.sh"))
        .args(args)
        .arg("--from")
        .arg(&from)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn install_puts_everything_in_place_keeps_configuration_and_follows_the_prefix() {
    let dir = TempDir::new("install");
    let root = dir.path().join("root");
    let o = install(&["--destdir", root.to_str().unwrap(), "--robot", "r1"]);
    assert!(o.status.success(), "{}{}", text(&o.stdout), text(&o.stderr));
    for b in [
        "bridge-serial",
        "controller",
        "recorder",
        "robot-system",
        "mission",
        "replay",
        "viewer",
        "ros2-gateway",
        "identify",
    ] {
        let p = root.join("usr/local/bin").join(b);
        assert!(p.is_file(), "{} installed", p.display());
        let v = Command::new(&p).arg("--version").output().unwrap();
        assert!(text(&v.stdout).starts_with(b), "{b} --version: {}", text(&v.stdout));
    }
    for u in ["bridge", "controller", "recorder", "ros2-gateway"] {
        let t = std::fs::read_to_string(root.join(format!("etc/systemd/system/pioneer-{u}@.service"))).unwrap();
        assert!(t.contains("ExecStart=/usr/local/bin/"), "{u}: {t}");
        assert!(
            t.contains("Environment=PIONEER_IOX2_ROOT=/run/pioneer/iceoryx2") && t.contains("RuntimeDirectory=pioneer")
        );
    }
    let scenario = root.join("etc/pioneer/scenario.toml");
    assert_eq!(
        std::fs::read_to_string(&scenario).unwrap(),
        std::fs::read_to_string(workspace_root().join("scenarios/deploy.toml")).unwrap(),
        "the deploy profile is the installed scenario"
    );
    assert!(root.join("etc/pioneer/pioneer.env.example").is_file());
    // configuration an operator edited is kept; the new version goes beside it
    let env = root.join("etc/pioneer/r1.env");
    std::fs::write(&env, "PIONEER_LINK=--tcp robot:8101\n").unwrap();
    let o = install(&["--destdir", root.to_str().unwrap(), "--robot", "r1"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains(&format!("kept {}", env.display())), "{}", text(&o.stdout));
    assert_eq!(std::fs::read_to_string(&env).unwrap(), "PIONEER_LINK=--tcp robot:8101\n");
    assert!(root.join("etc/pioneer/r1.env.new").is_file());
    // --prefix: the units run the binaries where it puts them
    let opt = dir.path().join("opt-root");
    let o = install(&["--destdir", opt.to_str().unwrap(), "--prefix", "/opt/pioneer"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(opt.join("opt/pioneer/bin/controller").is_file());
    let t = std::fs::read_to_string(opt.join("etc/systemd/system/pioneer-controller@.service")).unwrap();
    assert!(t.contains("ExecStart=/opt/pioneer/bin/controller run") && !t.contains("/usr/local"), "{t}");
    // bad input: one line, exit 2
    for args in [vec!["--prefix", "relative"], vec!["--robot", "a b"], vec!["--frobnicate"]] {
        let o = install(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o.stderr));
        assert!(text(&o.stderr).starts_with("install.sh: error: "), "{args:?}: {}", text(&o.stderr));
    }
    // the installed units verify (their binaries exist once the staging root is prefixed)
    let mut paths = vec![];
    for u in ["bridge", "controller", "recorder", "ros2-gateway"] {
        let t = std::fs::read_to_string(root.join(format!("etc/systemd/system/pioneer-{u}@.service"))).unwrap();
        let p = dir.path().join(format!("pioneer-{u}@ci.service"));
        std::fs::write(&p, t.replace("/usr/local/bin/", &format!("{}/usr/local/bin/", root.display()))).unwrap();
        paths.push(p);
    }
    let out = Command::new("systemd-analyze").arg("verify").args(&paths).output().expect("systemd-analyze (systemd)");
    let stderr = text(&out.stderr);
    assert!(out.status.success() && !stderr.contains("pioneer-"), "systemd-analyze:\n{stderr}");
}

/// A unit's settings (`Key=value`, the last of each; `Environment=` collected).
struct Unit {
    exec: String,
    env: Vec<(String, String)>,
}

fn unit(path: &Path) -> Unit {
    let t = std::fs::read_to_string(path).unwrap();
    let mut exec = String::new();
    let mut env = vec![];
    for l in t.lines() {
        if let Some(v) = l.strip_prefix("ExecStart=") {
            exec = v.to_string();
        } else if let Some(v) = l.strip_prefix("Environment=") {
            let (k, val) = v.split_once('=').unwrap();
            env.push((k.to_string(), val.to_string()));
        }
    }
    Unit { exec, env }
}

/// The environment file's variables (each split into words, as systemd does with `$VAR`).
fn env_file(path: &Path) -> HashMap<String, String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim_start().starts_with('#') && l.contains('='))
        .map(|l| {
            let (k, v) = l.split_once('=').unwrap();
            // systemd removes the double quotes around a value
            let v = v.trim();
            let v = v.strip_prefix('"').and_then(|v| v.strip_suffix('"')).unwrap_or(v);
            (k.trim().to_string(), v.to_string())
        })
        .collect()
}

/// `install.sh --help` prints its whole comment block: every line of it, none broken.
#[test]
fn install_help_prints_its_whole_usage() {
    let o = install(&["--help"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let help = text(&o.stdout);
    let script = std::fs::read_to_string(workspace_root().join("deploy/install.sh")).unwrap();
    let block: Vec<&str> = script.lines().skip(1).take_while(|l| l.starts_with('#')).collect();
    assert_eq!(help.lines().count(), block.len(), "{help}");
    assert!(help.trim_end().ends_with("(and pioneer-ros2-gateway@ID to see the robot from ROS 2)"), "{help}");
    assert!(help.lines().next().unwrap().ends_with("recorder,") && !help.contains("\nros2-gateway),\n"), "{help}");
}

/// A shell that sources the environment file sees what systemd passes (issue 28: a unit's
/// command can be run by hand).
#[test]
fn a_shell_sources_the_environment_file_as_systemd_reads_it() {
    let example = workspace_root().join("deploy/pioneer.env.example");
    let by_systemd = env_file(&example);
    assert!(by_systemd.len() >= 7, "{by_systemd:?}");
    let script = format!("set -a; . '{}'; set +a; env", example.display());
    let o = Command::new("sh").args(["-c", &script]).env_clear().output().unwrap();
    assert!(o.status.success(), "sh cannot source it: {}", text(&o.stderr));
    let out = text(&o.stdout);
    for (k, v) in &by_systemd {
        let line = format!("{k}={v}");
        assert!(out.lines().any(|l| l == line), "the shell sees {k} otherwise than systemd ({line}):\n{out}");
    }
}

/// An ExecStart line as systemd would run it for instance `id`: `%i`, `${STATE_DIRECTORY}` and
/// `$VAR` substituted, and the staging root in front of the installed paths.
fn command_line(u: &Unit, id: &str, vars: &HashMap<String, String>, state: &Path, root: &Path) -> Vec<String> {
    let staged = |w: &str| {
        if w.starts_with("/usr/local/") || w.starts_with("/etc/pioneer/") {
            format!("{}{w}", root.display())
        } else {
            w.to_string()
        }
    };
    let mut words = vec![];
    for w in u.exec.split_whitespace() {
        let w = w.replace("%i", id).replace("${STATE_DIRECTORY}", state.to_str().unwrap());
        if let Some(var) = w.strip_prefix('$') {
            words.extend(
                vars.get(var).map(|v| v.split_whitespace().map(staged).collect::<Vec<_>>()).unwrap_or_default(),
            );
        } else {
            words.push(staged(&w));
        }
    }
    words
}

/// Starts `words` as user nobody with the unit's `Environment=` (the iceoryx2 root moved into
/// the staging root, as the runtime directory systemd would make). The unit's `Limit*=` are
/// not applied (a container may not raise them): the real-time options then warn and the
/// processes run unprivileged, as they must.
fn start_as_nobody(name: &str, words: &[String], u: &Unit, root: &Path, dir: &Path) -> Proc {
    let mut args = vec!["--reuid=65534", "--regid=65534", "--clear-groups"];
    args.extend(words.iter().map(String::as_str));
    let run = root.join("run/pioneer").display().to_string();
    let env: Vec<(String, String)> = u.env.iter().map(|(k, v)| (k.clone(), v.replace("/run/pioneer", &run))).collect();
    Proc::spawn_env(name, Path::new("/usr/bin/setpriv"), &args, dir, &env)
}

fn chown_nobody(p: &Path) {
    let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
    // SAFETY: chown of a path this test made.
    assert_eq!(unsafe { libc::chown(c.as_ptr(), 65534, 65534) }, 0, "chown {}", p.display());
}

#[test]
fn the_installed_units_run_as_a_non_root_user_and_append_to_their_logs() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: needs root (to run the units as nobody)");
        return;
    }
    let dir = TempDir::new("install-run");
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let root = dir.path().join("root");
    let id = robot_id("installed");
    let o = install(&["--destdir", root.to_str().unwrap(), "--robot", &id]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    // the robot: the firmware emulator on TCP; the env file points the bridge at it
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let addr = format!("127.0.0.1:{port}");
    let e = Proc::spawn("emulator", &bin("arcos"), &["--motion", "paper", "--tcp", &addr], dir.path());
    e.wait_for("firmware emulator", 20 * S);
    let env_path = root.join(format!("etc/pioneer/{id}.env"));
    let mut vars = env_file(&env_path);
    vars.insert("PIONEER_LINK".into(), format!("--tcp {addr}"));
    // the runtime and state directories systemd makes for User=
    let state = root.join("var/lib/pioneer").join(&id);
    std::fs::create_dir_all(&state).unwrap();
    std::fs::create_dir_all(root.join("run/pioneer")).unwrap();
    for p in [root.join("var/lib/pioneer").as_path(), &state, &root.join("run/pioneer")] {
        chown_nobody(p);
    }
    let units: PathBuf = root.join("etc/systemd/system");
    let (bu, cu, ru, gu) = (
        unit(&units.join("pioneer-bridge@.service")),
        unit(&units.join("pioneer-controller@.service")),
        unit(&units.join("pioneer-recorder@.service")),
        unit(&units.join("pioneer-ros2-gateway@.service")),
    );
    let bridge = start_as_nobody("bridge", &command_line(&bu, &id, &vars, &state, &root), &bu, &root, dir.path());
    bridge.wait_for("robot connected", 30 * S);
    let rec = start_as_nobody("recorder", &command_line(&ru, &id, &vars, &state, &root), &ru, &root, dir.path());
    rec.wait_for("recording", 20 * S);
    // the gateway as the installed unit runs it (read-only: PIONEER_ROS2 is empty)
    let mut gw = start_as_nobody("ros2-gateway", &command_line(&gu, &id, &vars, &state, &root), &gu, &root, dir.path());
    gw.wait_for("serving the robot on ROS 2", 20 * S);
    let g = gw.stderr();
    assert!(g.contains("\"accept_paths\":false") || g.contains("accept_paths=false"), "{g}");
    let ctl_line = command_line(&cu, &id, &vars, &state, &root);
    let mut ctl = start_as_nobody("controller", &ctl_line, &cu, &root, dir.path());
    ctl.wait_for("tracking started", 30 * S);
    std::thread::sleep(3 * S);
    ctl.interrupt();
    assert!(ctl.wait_exit(10 * S).is_some_and(|s| s.success()), "controller:\n{}", ctl.stderr());
    let log = state.join("controller.csv");
    let first = Csv::read(&log);
    assert!(first.rows.len() > 20, "the controller logged {} rows", first.rows.len());
    // a restart (systemd's Restart=on-failure, or the operator's) appends to the same log
    let mut ctl = start_as_nobody("controller-again", &ctl_line, &cu, &root, dir.path());
    ctl.wait_for("tracking started", 30 * S);
    std::thread::sleep(2 * S);
    ctl.interrupt();
    assert!(ctl.wait_exit(10 * S).is_some_and(|s| s.success()), "controller:\n{}", ctl.stderr());
    let second = Csv::read(&log);
    assert!(second.rows.len() > first.rows.len() + 10, "appended: {} then {}", first.rows.len(), second.rows.len());
    assert_eq!(&second.rows[..first.rows.len()], &first.rows[..], "the first session's rows are kept");
    // the installed controller holds still until given work (the deploy profile, --idle): the
    // first start and the restart with no kept mission send zeros only (issue 26)
    for (name, v) in [("u_ref", second.f64s("u_ref")), ("w_ref", second.f64s("w_ref"))] {
        assert!(v.iter().all(|x| *x == 0.0), "{name}: the installed controller moved the robot unasked");
    }
    let mut rec = rec;
    rec.interrupt();
    assert!(rec.wait_exit(10 * S).is_some_and(|s| s.success()), "recorder:\n{}", rec.stderr());
    // it recorded both controller sessions, and missed nothing
    let err = rec.stderr();
    let stopped = err.lines().find(|l| l.contains("recorder stopped")).unwrap_or_else(|| panic!("{err}"));
    let n = |key: &str| -> u64 {
        let k = format!("\"{key}\":");
        let i = stopped.find(&k).unwrap_or_else(|| panic!("{key} in {stopped}")) + k.len();
        stopped[i..].split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
    };
    assert!(n("commands") as usize >= second.rows.len(), "{stopped}");
    assert_eq!((n("states_missed"), n("commands_missed")), (0, 0), "{stopped}");
    gw.interrupt();
    assert!(gw.wait_exit(10 * S).is_some_and(|s| s.success()), "ros2-gateway:\n{}", gw.stderr());
    assert!(gw.stderr().contains("gateway stopped"), "{}", gw.stderr());
    let mut bridge = bridge;
    bridge.interrupt();
    assert!(bridge.wait_exit(10 * S).is_some_and(|s| s.success()), "bridge:\n{}", bridge.stderr());
    let recording = state.join("recording");
    // both controller sessions replay bit for bit: the restarted one took up the kept mission
    // record, which the recording lacks, but it sent a snapshot at its first state and replay
    // takes it up from there (issue 20)
    let r = Command::new(bin("replay")).arg(&recording).output().unwrap();
    let out = text(&r.stdout);
    assert!(out.contains("2 controller sessions") && out.contains("kept mission record"), "{out}");
    for k in [1, 2] {
        let l = out.lines().find(|l| l.contains(&format!("session {k}:"))).unwrap_or_else(|| panic!("{out}"));
        assert!(l.contains(&format!("session {k}: 0 of ")), "session {k} is bit-identical: {out}");
    }
    assert!(out.contains("replayed from the controller's snapshots"), "{out}");
    assert_eq!(r.status.code(), Some(0), "{out}{}", text(&r.stderr));
    // everything the processes made is the service user's
    use std::os::unix::fs::MetadataExt;
    for p in [log, recording, root.join("run/pioneer/iceoryx2")] {
        assert_eq!(std::fs::metadata(&p).unwrap().uid(), 65534, "{} is nobody's", p.display());
    }
}
