//! Control from another shell, configuration errors, systemd readiness and access control.

use hawkeye_e2e::{all_running, binary, stage, Harness};
use std::os::unix::net::UnixDatagram;
use std::time::Duration;

/// `hawkeye restart detector` restarts only the detector.
#[test]
fn restart_command_restarts_only_the_named_stage() {
    let mut h = Harness::new("rst");
    let cfg = h.config("");
    let _run = h.spawn_run(&cfg, &["--duration", "20"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("up");
    let old = stage(&s, "detector")["pid"].clone();
    let out = h.hawkeye(&cfg, &["restart", "detector"]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = h
        .wait_status(&cfg, Duration::from_secs(10), |s| {
            stage(s, "detector")["restarts"] == 1 && all_running(s)
        })
        .expect("detector restarted");
    assert_ne!(stage(&s, "detector")["pid"], old);
    assert_eq!(stage(&s, "sensor")["restarts"], 0);
    assert_eq!(stage(&s, "predictor")["restarts"], 0);
    // A mistyped stage is refused by name.
    let out = h.hawkeye(&cfg, &["restart", "detecter"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown stage \"detecter\""));
}

/// `hawkeye stop` ends the pipeline with exit 0 and leaves nothing of the instance in /dev/shm.
#[test]
fn stop_command_leaves_no_shared_memory_behind() {
    let mut h = Harness::new("stop");
    let cfg = h.config("");
    let run = h.spawn_run(&cfg, &[]);
    h.wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("up");
    assert!(
        !h.shm_files().is_empty(),
        "a running pipeline has shared memory"
    );
    let out = h.hawkeye(&cfg, &["stop"]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = h.wait_output(run, Duration::from_secs(20));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(h.shm_files().is_empty(), "left behind: {:?}", h.shm_files());
    // And the instance is no longer reachable.
    let out = h.hawkeye(&cfg, &["status"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no hawkeye pipeline is running"));
}

/// A mistyped key is refused with its name, the file and the line, before anything starts.
#[test]
fn unknown_config_key_names_the_key_the_file_and_the_line() {
    let h = Harness::new("cfg");
    let cfg = h.config("[camera]\nfps = 100.0\nexposure = 3\n");
    let out = h
        .hawkeye(&cfg, &["run", "--duration", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("exposure"), "{stderr}");
    assert!(stderr.contains(&cfg.display().to_string()), "{stderr}");
    assert!(stderr.contains("line 4"), "{stderr}");
    assert!(h.shm_files().is_empty());
}

/// READY=1 reaches the NOTIFY_SOCKET once every stage has beaten.
#[test]
fn ready_is_sent_to_the_notify_socket() {
    let h = Harness::new("ntf");
    let cfg = h.config("");
    let sock_path = h.dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    let mut cmd = h.hawkeye(&cfg, &["run", "--duration", "3"]);
    cmd.env("NOTIFY_SOCKET", &sock_path)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    let mut child = cmd.spawn().unwrap();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    while let Ok(n) = sock.recv(&mut buf) {
        let msg = String::from_utf8_lossy(&buf[..n]).into_owned();
        let ready = msg.contains("READY=1");
        got.push(msg);
        if ready {
            break;
        }
    }
    let _ = child.wait();
    assert!(
        got.iter().any(|m| m.contains("READY=1")),
        "notifications: {got:?}"
    );
}

/// Another user is refused control with a clear message.
#[test]
fn another_user_is_refused_control() {
    if !nix::unistd::geteuid().is_root() {
        println!("skipped: switching to another uid needs root");
        return;
    }
    let mut h = Harness::new("uid");
    let cfg = h.config("");
    let _run = h.spawn_run(&cfg, &["--duration", "20"]);
    h.wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("up");
    // The other user needs a copy of the binary and the config it can read.
    let dir = tempfile::tempdir().unwrap();
    let exe = dir.path().join("hawkeye");
    std::fs::copy(binary("hawkeye"), &exe).unwrap();
    let conf = dir.path().join("c.toml");
    std::fs::copy(&cfg, &conf).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::set_permissions(&conf, std::fs::Permissions::from_mode(0o644)).unwrap();
    use std::os::unix::process::CommandExt;
    for verb in [&["status"][..], &["stop"][..], &["restart", "detector"][..]] {
        let out = std::process::Command::new(&exe)
            .args(verb)
            .args([
                "--config",
                conf.to_str().unwrap(),
                "--instance",
                &h.instance,
            ])
            .uid(65534)
            .gid(65534)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{verb:?} succeeded as nobody");
        assert!(stderr.contains("refused"), "{verb:?}: {stderr}");
    }
    // The pipeline is untouched.
    let s = h.status(&cfg).expect("still running");
    assert!(
        all_running(&s) && stage(&s, "detector")["restarts"] == 0,
        "{s}"
    );
}

/// SIGTERM (what systemd sends) stops the stages, removes the shared memory and exits 0.
#[test]
fn sigterm_stops_the_pipeline_cleanly_with_exit_zero() {
    let mut h = Harness::new("term");
    let cfg = h.config("");
    let run = h.spawn_run(&cfg, &["--json"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), |s| {
            all_running(s) && s["frames_published"].as_u64() > Some(10)
        })
        .expect("up");
    let stage_pids: Vec<i32> = ["sensor", "detector", "predictor"]
        .iter()
        .map(|n| stage(&s, n)["pid"].as_i64().unwrap() as i32)
        .collect();
    let pid = nix::unistd::Pid::from_raw(h.child(run).id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
    let out = h.wait_output(run, Duration::from_secs(20));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["frames_published"].as_u64().unwrap() > 0, "{v}");
    for p in stage_pids {
        assert!(
            nix::sys::signal::kill(nix::unistd::Pid::from_raw(p), None).is_err(),
            "stage {p} survived"
        );
    }
    assert!(h.shm_files().is_empty(), "left behind: {:?}", h.shm_files());
}

/// A number model that is not there is a configuration error: the detector exits 2 naming the
/// path and the command that rebuilds the model, and the supervisor stops with exit 2 instead
/// of restarting it.
#[test]
fn a_missing_number_model_is_a_configuration_error_naming_the_path() {
    let mut h = Harness::new("model");
    let cfg = h.config("[detector]\nnumber_model = \"/nonexistent\"\n");
    let run = h.spawn_run(&cfg, &["--duration", "20", "--json"]);
    let out = h.wait_output(run, Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("number model /nonexistent"), "{stderr}");
    assert!(stderr.contains("tools/train_number.py"), "{stderr}");
    assert!(stderr.contains("refused its configuration"), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(stage(&v, "detector")["restarts"], 0, "{v}");
    assert!(h.shm_files().is_empty(), "{:?}", h.shm_files());
}
