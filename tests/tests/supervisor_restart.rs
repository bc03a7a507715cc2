//! Supervision: crashes, hangs and crash loops of single stages.

use hawkeye_e2e::{all_running, frames_the_sensor_lost, stage, Harness};
use hawkeye_shared::messages::{track_state, AimCommand};
use hawkeye_shared::services;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::time::{Duration, Instant};

fn pid_of(status: &serde_json::Value, name: &str) -> i32 {
    stage(status, name)["pid"].as_i64().expect("pid") as i32
}

/// SIGKILL of the detector: only the detector restarts, and the sensor's frame sequence has no
/// gap (it never depended on the detector).
#[test]
fn killed_detector_is_restarted_alone_and_the_sensor_keeps_its_sequence() {
    let mut h = Harness::new("kill");
    let cfg = h.config("");
    let run = h.spawn_run(&cfg, &["--duration", "6", "--json"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("pipeline came up");
    let old = pid_of(&s, "detector");
    std::thread::sleep(Duration::from_millis(500));
    kill(Pid::from_raw(old), Signal::SIGKILL).unwrap();
    let s = h
        .wait_status(&cfg, Duration::from_secs(10), |s| {
            stage(s, "detector")["restarts"] == 1 && all_running(s)
        })
        .expect("detector restarted");
    assert_ne!(pid_of(&s, "detector"), old);
    let downtime = stage(&s, "detector")["last_downtime_ms"]
        .as_f64()
        .expect("downtime");
    assert!(downtime > 0.0, "{s}");
    let out = h.wait_output(run, Duration::from_secs(30));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Every gap in the sensor's sequence is a deadline it missed itself (a host stall),
    // none is a frame lost to the detector's death.
    assert_eq!(
        v["sensor_seq_gaps"].as_u64(),
        Some(frames_the_sensor_lost(&stderr)),
        "{v}\n{stderr}"
    );
    assert_eq!(stage(&v, "sensor")["restarts"], 0, "{v}");
    assert_eq!(stage(&v, "predictor")["restarts"], 0, "{v}");
    assert_eq!(stage(&v, "detector")["restarts"], 1, "{v}");
}

/// SIGSTOP of the predictor: it stops beating, so the supervisor kills and restarts it.
#[test]
fn stopped_predictor_is_killed_and_restarted_on_its_missed_heartbeat() {
    let mut h = Harness::new("hang");
    let cfg = h.config("[supervisor]\nheartbeat_deadline_ms = 400\n");
    let _run = h.spawn_run(&cfg, &["--duration", "20"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("pipeline came up");
    let old = pid_of(&s, "predictor");
    kill(Pid::from_raw(old), Signal::SIGSTOP).unwrap();
    let s = h
        .wait_status(&cfg, Duration::from_secs(10), |s| {
            stage(s, "predictor")["restarts"] == 1 && all_running(s)
        })
        .expect("predictor restarted");
    assert_ne!(pid_of(&s, "predictor"), old);
    // The stopped process is gone (killed and reaped), not left behind stopped.
    assert!(
        kill(Pid::from_raw(old), None).is_err(),
        "old predictor {old} still exists"
    );
    assert_eq!(stage(&s, "detector")["restarts"], 0);
}

/// A detector that hangs (SIGSTOP) until the supervisor restarts it leaves the predictor
/// without lists: after the last list's own command it coasts its tracks for
/// `predictor.coast_ms` (100 here: at most one command per 10 ms), then sends exactly one
/// command with fire 0 and track lost, and nothing more until the restarted detector's
/// lists arrive. Counted in commands and frame sequences, not timed.
#[test]
fn a_hung_detector_leaves_the_predictor_coasting_then_stopped_until_it_is_back() {
    let mut h = Harness::new("coast");
    let cfg =
        h.config("[supervisor]\nheartbeat_deadline_ms = 2000\n[predictor]\ncoast_ms = 100.0\n");
    let _run = h.spawn_run(&cfg, &["--duration", "60"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("pipeline came up");
    let node = services::create_node(&h.instance, "coast-test-probe").unwrap();
    let aims = services::aim_service(&node)
        .unwrap()
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .unwrap();
    let next = |until: Instant| -> Option<AimCommand> {
        while Instant::now() < until {
            match aims.receive() {
                Ok(Some(c)) => return Some(*c.payload()),
                _ => std::thread::sleep(Duration::from_millis(1)),
            }
        }
        None
    };
    // Firing at the arena's robot first.
    let deadline = Instant::now() + Duration::from_secs(30);
    while next(deadline).expect("the pipeline never fires").fire == 0 {}
    while let Ok(Some(_)) = aims.receive() {}
    kill(Pid::from_raw(pid_of(&s, "detector")), Signal::SIGSTOP).unwrap();
    // One second of commands, well inside the 2 s heartbeat deadline: the detector is still
    // stopped throughout.
    let window = Instant::now() + Duration::from_secs(1);
    let mut cmds = Vec::new();
    while let Some(c) = next(window) {
        cmds.push(c);
    }
    let last_seq = cmds
        .iter()
        .map(|c| c.frame_seq)
        .max()
        .expect("no command at all");
    let after: Vec<&AimCommand> = cmds.iter().filter(|c| c.frame_seq == last_seq).collect();
    // The last list's own command, then the coast, then the stop, and nothing after it.
    let (stop, coast) = after[1..]
        .split_last()
        .expect("no coast and no stop command");
    assert_eq!(
        (stop.track_state, stop.fire, stop.target),
        (track_state::LOST, 0, 0),
        "{after:?}"
    );
    assert!(
        coast.iter().all(|c| c.track_state != track_state::LOST),
        "{after:?}"
    );
    assert!(
        coast.len() <= 12,
        "{} coast commands for 100 ms",
        coast.len()
    );
    assert_eq!(
        cmds.last().map(|c| c.frame_seq),
        Some(last_seq),
        "a command for a newer frame while the detector was stopped"
    );
    // The supervisor kills and restarts the hung detector: lists, and aim, come back.
    let back = Instant::now() + Duration::from_secs(20);
    loop {
        let c = next(back).expect("no command after the detector's restart");
        if c.frame_seq > last_seq {
            break;
        }
        assert_eq!(
            c.fire, 0,
            "fired after the stop, before the detector was back"
        );
    }
}

/// A stage that dies at start-up is restarted with backoff until the intensity limit stops the
/// whole pipeline with a non-zero exit (so systemd restarts the tree).
#[test]
fn crash_looping_stage_hits_the_intensity_limit_and_the_supervisor_exits_non_zero() {
    let mut h = Harness::new("loop");
    let cfg = h.config(
        "[supervisor]\nmax_restarts = 3\nbackoff_initial_ms = 50\n[stages.detector]\nprogram = \"/bin/false\"\n",
    );
    let run = h.spawn_run(&cfg, &["--json"]);
    let started = std::time::Instant::now();
    let out = h.wait_output(run, Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("more than 3 restarts"), "{stderr}");
    // Backoff 50 + 100 + 200 ms before the fourth failure: not an instant storm.
    assert!(started.elapsed() >= Duration::from_millis(350));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(stage(&v, "detector")["restarts"], 3, "{v}");
    assert!(h.shm_files().is_empty(), "{:?}", h.shm_files());
}

/// A /dev/shm too small for the sensor's frame pool (8 MB against 33): the sensor stops at
/// start-up naming the space, the size it needs and how to give it more — never a SIGBUS
/// mid-run when a pool page is first touched — and the restarts end in the intensity limit.
/// Runs in a private mount namespace (`unshare`, as root here) so the machine's /dev/shm is
/// untouched; where that is refused the test says why and checks nothing.
#[test]
fn a_dev_shm_too_small_for_the_frame_pool_is_named_at_start_up() {
    let mut h = Harness::new("shm");
    let cfg = h.config("[supervisor]\nmax_restarts = 2\nbackoff_initial_ms = 50\n");
    let probe = std::process::Command::new("unshare")
        .args(["--mount", "--propagation", "private", "--", "true"])
        .output();
    if !probe.as_ref().is_ok_and(|o| o.status.success()) {
        eprintln!("no mount namespace here (unshare --mount refused: not root?); not checked");
        return;
    }
    let child = std::process::Command::new("unshare")
        .args(["--mount", "--propagation", "private", "--", "sh", "-c"])
        .arg("mount -t tmpfs -o size=8m hawkeye-test /dev/shm && exec \"$0\" \"$@\"")
        .arg(hawkeye_e2e::binary("hawkeye"))
        .args(["run", "--json", "--config"])
        .arg(&cfg)
        .args(["--instance", &h.instance])
        .env("HAWKEYE_LOG", "info")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("starting hawkeye run in a mount namespace");
    let run = h.adopt(child);
    let out = h.wait_output(run, Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.contains("No space left on device"))
        .unwrap_or_else(|| panic!("no start-up error names the space:\n{stderr}"));
    assert!(
        line.contains("hawkeye-sensor")
            && line.contains("(32.7 MB)")
            && line.contains("/dev/shm has only")
            && line.contains("free of 8 MB")
            && line.contains("--shm-size"),
        "{line}"
    );
    assert!(
        !stderr.contains("signal 7"),
        "a stage died of SIGBUS:\n{stderr}"
    );
}

/// A SIGKILLed supervisor leaves no orphans that block the next run of the same instance.
#[test]
fn after_the_supervisor_is_sigkilled_the_next_run_starts_clean() {
    let mut h = Harness::new("sup");
    let cfg = h.config("");
    let first = h.spawn_run(&cfg, &[]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("pipeline came up");
    let pids: Vec<i32> = ["sensor", "detector", "predictor"]
        .iter()
        .map(|n| pid_of(&s, n))
        .collect();
    h.child(first).kill().unwrap();
    let _ = h.child(first).wait();
    // The stages notice their supervisor is gone and exit on their own.
    let start = std::time::Instant::now();
    while pids.iter().any(|p| kill(Pid::from_raw(*p), None).is_ok()) {
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "orphaned stages still alive"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = h.spawn_run(&cfg, &["--duration", "2", "--json"]);
    let out = h.wait_output(second, Duration::from_secs(30));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["aim_commands"].as_u64().unwrap() > 50, "{v}");
    assert!(h.shm_files().is_empty(), "{:?}", h.shm_files());
}

/// The first CPU this process may run on, and whether it holds CAP_SYS_NICE (bit 23 of CapEff).
fn first_cpu_and_cap_sys_nice() -> (u32, bool) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let field = |k: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(k))
            .unwrap()
            .trim()
            .to_string()
    };
    let list = field("Cpus_allowed_list:");
    let first = list
        .split([',', '-'])
        .next()
        .unwrap()
        .parse::<u32>()
        .unwrap();
    let cap_eff = u64::from_str_radix(&field("CapEff:"), 16).unwrap();
    (first, cap_eff & (1 << 23) != 0)
}

/// `stages.*.cpus / scheduler / rt_priority / nice` are what the stage processes really have
/// (status reads them back from /proc), and a supervisor without CAP_SYS_NICE names the refused
/// real-time key and the privilege, and runs the stage time-shared with the rest of its
/// placement.
#[test]
fn stage_placement_is_applied_or_refused_naming_the_key_and_the_privilege() {
    let (cpu, privileged) = first_cpu_and_cap_sys_nice();
    let extra = format!(
        "[stages.detector]\ncpus = [{cpu}]\nscheduler = \"fifo\"\nrt_priority = 40\n\
         [stages.predictor]\nnice = 4\n"
    );
    let placement_of = |s: &serde_json::Value, name: &str| stage(s, name)["placement"].clone();

    let mut h = Harness::new("place");
    let cfg = h.config(&extra);
    h.spawn_run(&cfg, &["--duration", "20"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("pipeline came up");
    let det = placement_of(&s, "detector");
    assert_eq!(det["requested"]["scheduler"], "fifo", "{det}");
    assert_eq!(det["applied"]["cpus"], serde_json::json!([cpu]), "{det}");
    if privileged {
        assert_eq!(det["applied"]["scheduler"], "fifo", "{det}");
        assert_eq!(det["applied"]["rt_priority"], 40, "{det}");
        assert_eq!(det["refused"], serde_json::json!([]), "{det}");
    } else {
        assert_eq!(det["applied"]["scheduler"], "other", "{det}");
    }
    let pred = placement_of(&s, "predictor");
    assert_eq!(pred["applied"]["nice"], 4, "{pred}");
    assert_eq!(
        placement_of(&s, "sensor")["applied"]["scheduler"],
        "other",
        "a stage without placement keys runs as started"
    );
    drop(h);

    // The same configuration without the privilege: no CAP_SYS_NICE, RLIMIT_RTPRIO 0.
    let mut h = Harness::new("noplace");
    let cfg = h.config(&extra);
    let inner = h.hawkeye(&cfg, &["run", "--duration", "20"]);
    let child = std::process::Command::new("setpriv")
        .args(["--bounding-set=-sys_nice", "--inh-caps=-sys_nice", "--"])
        .args(["prlimit", "--rtprio=0", "--"])
        .arg(inner.get_program())
        .args(inner.get_args())
        .env("HAWKEYE_LOG", "info")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("setpriv and prlimit (util-linux) start hawkeye run");
    h.adopt(child);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("pipeline came up without the privilege");
    let det = placement_of(&s, "detector");
    let refused = det["refused"][0].as_str().unwrap_or_default();
    assert!(
        refused.starts_with("stages.detector.scheduler = \"fifo\"")
            && refused.contains("CAP_SYS_NICE")
            && refused.contains("LimitRTPRIO=40"),
        "{det}"
    );
    assert_eq!(det["applied"]["scheduler"], "other", "{det}");
    assert_eq!(det["applied"]["cpus"], serde_json::json!([cpu]), "{det}");
    assert_eq!(placement_of(&s, "predictor")["applied"]["nice"], 4);
}

/// The static configurations of this instance's iceoryx2 services (iceoryx2's default layout,
/// /tmp/iceoryx2/services) with their modification times.
fn service_files(instance: &str) -> Vec<(String, std::time::SystemTime)> {
    let prefix = services::instance_prefix(instance);
    let mut files: Vec<(String, std::time::SystemTime)> =
        std::fs::read_dir("/tmp/iceoryx2/services")
            .map(|it| {
                it.flatten()
                    .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
                    .filter_map(|e| {
                        let modified = e.metadata().ok()?.modified().ok()?;
                        Some((e.file_name().to_string_lossy().into_owned(), modified))
                    })
                    .collect()
            })
            .unwrap_or_default();
    files.sort();
    files
}

/// The supervisor holds every service from before the stages start, so a stage that dies
/// never takes a service with it and its next process creates none: a process killed while
/// creating a service would leave it locked, and every later one would hang opening it (what
/// `hawkeye soak`'s crash loop of the sensor found).
#[test]
fn a_killed_stage_leaves_every_service_in_place_and_its_successor_creates_none() {
    let mut h = Harness::new("held");
    let cfg = h.config("");
    h.spawn_run(&cfg, &["--duration", "20"]);
    let s = h
        .wait_status(&cfg, Duration::from_secs(20), all_running)
        .expect("pipeline came up");
    let before = service_files(&h.instance);
    assert!(before.len() >= 10, "the instance's services: {before:?}");
    for name in ["sensor", "detector", "predictor"] {
        let s = h
            .wait_status(&cfg, Duration::from_secs(20), all_running)
            .expect("all running");
        kill(Pid::from_raw(pid_of(&s, name)), Signal::SIGKILL).unwrap();
        h.wait_status(&cfg, Duration::from_secs(20), |t| {
            all_running(t) && pid_of(t, name) != pid_of(&s, name)
        })
        .unwrap_or_else(|| panic!("{name} restarted"));
    }
    drop(s);
    assert_eq!(
        service_files(&h.instance),
        before,
        "a service was removed or created again"
    );
}
