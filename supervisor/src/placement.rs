//! Where and how urgently a stage runs: CPU affinity, scheduling policy and nice value
//! (`stages.<stage>.cpus`, `scheduler`, `rt_priority`, `nice`).
//!
//! The supervisor applies placement by starting the stage through util-linux's `taskset` and
//! `chrt` and coreutils' `nice`, which set it on themselves and then exec the stage, so the
//! stage's pid, process group and every thread it later starts carry the placement from its
//! first instruction. Each part is first tried once on a probe process (`cat` of its own
//! `/proc/self/stat` and `status`), read back, and dropped with a warning naming the key and
//! the privilege when the kernel refused it: a robot whose service lacks CAP_SYS_NICE still
//! aims, time-shared, and `hawkeye status` says why. What a running stage really has is read
//! back from `/proc/<pid>` for `status`.

use hawkeye_shared::config::{SchedPolicy, StageConfig};
use std::ffi::OsString;
use std::process::Command;

/// The placement one stage asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placement {
    /// CPUs it may run on; empty: any.
    pub cpus: Vec<u32>,
    /// Scheduling policy.
    pub scheduler: SchedPolicy,
    /// Real-time priority (fifo / rr), else 0.
    pub rt_priority: u8,
    /// Nice value (other), else 0.
    pub nice: i8,
}

/// What a process has, read from `/proc/<pid>/stat` and `/proc/<pid>/status`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Applied {
    /// CPUs it may run on.
    pub cpus: Vec<u32>,
    /// "other", "fifo", "rr" or the kernel's policy number for others (batch, idle, deadline).
    pub scheduler: String,
    /// Real-time priority (0 when time-shared).
    pub rt_priority: u32,
    /// Nice value.
    pub nice: i32,
}

/// A placement after probing: the wrapper that applies what the kernel allows, and why the
/// rest was dropped.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Probed {
    /// Programs and arguments put before the stage's own command line.
    pub prefix: Vec<OsString>,
    /// One line per refused part, naming the key, what the kernel said and what to grant.
    pub refused: Vec<String>,
}

impl Placement {
    /// The placement keys of a stage's configuration.
    pub fn of(sc: &StageConfig) -> Placement {
        Placement {
            cpus: sc.cpus.clone(),
            scheduler: sc.scheduler,
            rt_priority: sc.rt_priority,
            nice: sc.nice,
        }
    }

    /// True when nothing is asked for.
    pub fn is_default(&self) -> bool {
        self.cpus.is_empty() && self.scheduler == SchedPolicy::Other && self.nice == 0
    }

    /// The JSON `status` shows as `placement.requested`.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "cpus": self.cpus, "scheduler": self.scheduler.name(),
            "rt_priority": self.rt_priority, "nice": self.nice,
        })
    }

    fn affinity_prefix(&self) -> Vec<OsString> {
        if self.cpus.is_empty() {
            return Vec::new();
        }
        let list: Vec<String> = self.cpus.iter().map(u32::to_string).collect();
        vec!["taskset".into(), "-c".into(), list.join(",").into()]
    }

    fn policy_prefix(&self) -> Vec<OsString> {
        let flag = match self.scheduler {
            SchedPolicy::Other if self.nice == 0 => return Vec::new(),
            SchedPolicy::Other => {
                return vec!["nice".into(), "-n".into(), self.nice.to_string().into()]
            }
            SchedPolicy::Fifo => "-f",
            SchedPolicy::Rr => "-r",
        };
        vec![
            "chrt".into(),
            flag.into(),
            self.rt_priority.to_string().into(),
        ]
    }

    /// Tries affinity and policy each on a probe process; keeps what took effect.
    /// `stage` names the keys in the refusal lines.
    pub fn probe(&self, stage: &str) -> Probed {
        let mut out = Probed::default();
        let affinity = self.affinity_prefix();
        if !affinity.is_empty() {
            match try_prefix(&affinity) {
                Ok(a) if a.cpus == self.cpus_sorted() => out.prefix.extend(affinity),
                Ok(a) => out.refused.push(format!(
                    "stages.{stage}.cpus = {:?}: the kernel gave CPUs {:?}; this machine lets hawkeye use {:?}",
                    self.cpus,
                    a.cpus,
                    allowed_cpus()
                )),
                Err(e) => out.refused.push(format!(
                    "stages.{stage}.cpus = {:?}: {e}; this machine lets hawkeye use CPUs {:?}",
                    self.cpus,
                    allowed_cpus()
                )),
            }
        }
        let policy = self.policy_prefix();
        if !policy.is_empty() {
            let took = try_prefix(&policy).map(|a| {
                a.scheduler == self.scheduler.name()
                    && a.rt_priority == u32::from(self.rt_priority)
                    && a.nice == i32::from(self.nice)
            });
            match took {
                Ok(true) => out.prefix.extend(policy),
                Ok(false) | Err(_) => out.refused.push(self.policy_refusal(stage, took.err())),
            }
        }
        out
    }

    fn cpus_sorted(&self) -> Vec<u32> {
        let mut c = self.cpus.clone();
        c.sort_unstable();
        c
    }

    fn policy_refusal(&self, stage: &str, error: Option<String>) -> String {
        let said = error.map(|e| format!(" ({e})")).unwrap_or_default();
        if self.scheduler == SchedPolicy::Other {
            format!(
                "stages.{stage}.nice = {} was refused{said}: a nice value below 0 needs CAP_SYS_NICE \
                 or RLIMIT_NICE (systemd: AmbientCapabilities=CAP_SYS_NICE or LimitNICE={}); the stage runs at nice 0",
                self.nice,
                20 - i32::from(self.nice)
            )
        } else {
            format!(
                "stages.{stage}.scheduler = {:?} with rt_priority {} was refused{said}: real time needs \
                 CAP_SYS_NICE or RLIMIT_RTPRIO >= {} (systemd: AmbientCapabilities=CAP_SYS_NICE or \
                 LimitRTPRIO={}; a container may also need a real-time CPU budget); the stage runs time-shared",
                self.scheduler.name(),
                self.rt_priority,
                self.rt_priority,
                self.rt_priority
            )
        }
    }
}

/// Runs `prefix cat /proc/self/stat /proc/self/status` and reads back what the probe got.
fn try_prefix(prefix: &[OsString]) -> Result<Applied, String> {
    let out = Command::new(&prefix[0])
        .args(&prefix[1..])
        .args(["cat", "/proc/self/stat", "/proc/self/status"])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", prefix[0].to_string_lossy()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    if !out.status.success() {
        return Err(if err.is_empty() {
            format!("{} exited with {}", prefix[0].to_string_lossy(), out.status)
        } else {
            err
        });
    }
    let (stat, status) = text
        .split_once('\n')
        .ok_or_else(|| "the probe printed no status".to_string())?;
    if !err.is_empty() {
        // nice(1) warns and runs the command anyway when it may not lower the value.
        return Err(err);
    }
    parse_proc(stat, status).ok_or_else(|| "the probe's /proc files did not parse".to_string())
}

/// What process `pid` has now, from /proc; None when it is gone.
pub fn read_back(pid: u32) -> Option<Applied> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    parse_proc(&stat, &status)
}

/// CPUs this process may use.
pub fn allowed_cpus() -> Vec<u32> {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| cpus_allowed(&s))
        .unwrap_or_default()
}

/// Parses a `/proc/<pid>/stat` line and the `/proc/<pid>/status` text.
pub fn parse_proc(stat: &str, status: &str) -> Option<Applied> {
    // Fields after the command name, which is in parentheses and may hold spaces: the first
    // after ")" is field 3 (state); nice is field 19, rt_priority 40, policy 41.
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let field = |n: usize| fields.get(n - 3).copied();
    let nice = field(19)?.parse().ok()?;
    let rt_priority = field(40)?.parse().ok()?;
    let scheduler = match field(41)?.parse::<u32>().ok()? {
        0 => "other".to_string(),
        1 => "fifo".to_string(),
        2 => "rr".to_string(),
        n => n.to_string(),
    };
    Some(Applied {
        cpus: cpus_allowed(status)?,
        scheduler,
        rt_priority,
        nice,
    })
}

/// The `Cpus_allowed_list:` line of a status text ("0-3,6") as CPU numbers.
fn cpus_allowed(status: &str) -> Option<Vec<u32>> {
    let line = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))?;
    let mut cpus = Vec::new();
    for part in line.trim().split(',').filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => cpus.extend(a.parse::<u32>().ok()?..=b.parse::<u32>().ok()?),
            None => cpus.push(part.parse().ok()?),
        }
    }
    Some(cpus)
}

#[cfg(test)]
mod tests {
    use super::*;

    const STAT: &str = "4242 (hawkeye-de tec) S 1 4242 4242 0 -1 4194560 500 0 0 0 10 5 0 0 -51 0 \
        3 0 900 1000000 300 18446744073709551615 1 1 0 0 0 0 0 0 0 0 0 0 17 1 50 1 0 0 0";

    #[test]
    fn proc_files_are_read_past_a_command_name_with_spaces() {
        let a = parse_proc(STAT, "Name:\tx\nCpus_allowed_list:\t0-2,5\n").unwrap();
        assert_eq!(a.cpus, vec![0, 1, 2, 5]);
        assert_eq!(a.scheduler, "fifo");
        assert_eq!(a.rt_priority, 50);
        assert_eq!(a.nice, 0);
    }

    #[test]
    fn the_wrapper_is_taskset_then_chrt_or_nice() {
        let mut p = Placement {
            cpus: vec![1, 0],
            scheduler: SchedPolicy::Fifo,
            rt_priority: 60,
            nice: 0,
        };
        let both: Vec<OsString> = p
            .affinity_prefix()
            .into_iter()
            .chain(p.policy_prefix())
            .collect();
        assert_eq!(
            both,
            ["taskset", "-c", "1,0", "chrt", "-f", "60"].map(OsString::from)
        );
        p.scheduler = SchedPolicy::Other;
        p.rt_priority = 0;
        p.nice = -5;
        assert_eq!(p.policy_prefix(), ["nice", "-n", "-5"].map(OsString::from));
        p.nice = 0;
        p.cpus.clear();
        assert!(p.is_default());
        assert!(p.affinity_prefix().is_empty() && p.policy_prefix().is_empty());
    }

    #[test]
    fn a_probe_keeps_what_the_kernel_granted_and_names_what_it_refused() {
        // CPU 1023 exists on no machine this runs on: the kernel refuses it, and the
        // refusal names the key and the CPUs that exist. Raising nice is always allowed.
        let p = Placement {
            cpus: vec![1023],
            scheduler: SchedPolicy::Other,
            rt_priority: 0,
            nice: 7,
        };
        let probed = p.probe("detector");
        assert_eq!(probed.prefix, ["nice", "-n", "7"].map(OsString::from));
        assert_eq!(probed.refused.len(), 1, "{:?}", probed.refused);
        assert!(probed.refused[0].starts_with("stages.detector.cpus = [1023]"));
        assert!(probed.refused[0].contains(&format!("{:?}", allowed_cpus())));
    }

    #[test]
    fn a_probe_of_the_cpu_this_runs_on_is_granted() {
        let cpu = allowed_cpus()[0];
        let p = Placement {
            cpus: vec![cpu],
            scheduler: SchedPolicy::Other,
            rt_priority: 0,
            nice: 0,
        };
        let probed = p.probe("sensor");
        assert!(probed.refused.is_empty(), "{:?}", probed.refused);
        assert_eq!(
            probed.prefix,
            [
                "taskset".into(),
                "-c".into(),
                OsString::from(cpu.to_string())
            ]
        );
    }
}
