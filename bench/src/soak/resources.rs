//! Memory and file descriptors of every hawkeye process over a soak: samples of each process
//! lifetime (one pid), and the slope of a least-squares line through each long enough one.
//! A leak shows as a slope; a restart starts a new lifetime instead of a drop in the line.

use std::collections::BTreeMap;

/// Lifetimes shorter than this, after their warm-up, give no slope, seconds.
pub const MIN_SPAN_S: f64 = 60.0;
/// The first seconds of a lifetime (start-up allocations) are not part of its line.
pub const WARM_UP_S: f64 = 10.0;

/// One sample of one process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Seconds since the soak started.
    pub t_s: f64,
    /// Resident set, MB.
    pub rss_mb: f64,
    /// Resident private and shared memory (RssAnon + RssShmem), MB: the resident set less the
    /// pages of mapped files (the executable and its libraries), which are bounded by their
    /// mappings and grow as new code paths first run.
    pub mem_mb: f64,
    /// Private memory (RssAnon) plus the extent of every /dev/shm mapping, MB: what the
    /// process holds, with shared pools counted by their size rather than by the pages it has
    /// touched so far. A reader that first reads one more chunk of the frame pool does not
    /// grow by it; one that maps a pool and never unmaps it does.
    pub memory_mb: f64,
    /// Open file descriptors.
    pub fds: f64,
}

/// Samples per process name and pid.
#[derive(Debug, Default)]
pub struct Resources {
    lives: BTreeMap<(String, u32), Vec<Sample>>,
}

impl Resources {
    /// Samples process `pid` (named `name`: supervisor, sensor, ...) at `t_s`; nothing when it
    /// is gone.
    pub fn sample(&mut self, name: &str, pid: u32, t_s: f64) {
        let Some((rss_mb, mem_mb, memory_mb, fds)) = read_proc(pid) else {
            return;
        };
        self.lives
            .entry((name.to_string(), pid))
            .or_default()
            .push(Sample {
                t_s,
                rss_mb,
                mem_mb,
                memory_mb,
                fds,
            });
    }

    /// Adds a sample directly (tests).
    pub fn push(&mut self, name: &str, pid: u32, s: Sample) {
        self.lives
            .entry((name.to_string(), pid))
            .or_default()
            .push(s);
    }

    /// Writes every sample as CSV: `process,pid,t_s,rss_mb,mem_mb,fds,memory_mb`, one line each, by
    /// process and pid, so a slope can be looked at (and plotted) behind its number.
    pub fn write_csv(&self, path: &std::path::Path) -> std::io::Result<()> {
        use std::fmt::Write as _;
        let mut text = String::from("process,pid,t_s,rss_mb,mem_mb,fds,memory_mb\n");
        for ((name, pid), samples) in &self.lives {
            for s in samples {
                let _ = writeln!(
                    text,
                    "{name},{pid},{:.2},{:.3},{:.3},{},{:.3}",
                    s.t_s, s.rss_mb, s.mem_mb, s.fds, s.memory_mb
                );
            }
        }
        std::fs::write(path, text)
    }

    /// Per process name: [`Slopes`], each the span-weighted mean of the slopes of its
    /// lifetimes of at least [`MIN_SPAN_S`] after [`WARM_UP_S`]; None when no lifetime was
    /// that long.
    pub fn slopes(&self) -> BTreeMap<String, Option<Slopes>> {
        let mut sums: BTreeMap<String, (f64, f64, f64, f64, f64)> = BTreeMap::new();
        let mut names: BTreeMap<String, Option<Slopes>> = BTreeMap::new();
        for ((name, _), samples) in &self.lives {
            names.entry(name.clone()).or_insert(None);
            let Some(t0) = samples.first().map(|s| s.t_s) else {
                continue;
            };
            let kept: Vec<&Sample> = samples.iter().filter(|s| s.t_s >= t0 + WARM_UP_S).collect();
            let span = match (kept.first(), kept.last()) {
                (Some(a), Some(b)) => b.t_s - a.t_s,
                _ => 0.0,
            };
            if span < MIN_SPAN_S || kept.len() < 3 {
                continue;
            }
            let rss = slope(kept.iter().map(|s| (s.t_s, s.rss_mb)));
            let fds = slope(kept.iter().map(|s| (s.t_s, s.fds)));
            let mem = slope(kept.iter().map(|s| (s.t_s, s.mem_mb)));
            let memory = slope(kept.iter().map(|s| (s.t_s, s.memory_mb)));
            let e = sums.entry(name.clone()).or_default();
            e.0 += rss * span;
            e.1 += fds * span;
            e.2 += mem * span;
            e.3 += span;
            e.4 += memory * span;
        }
        for (name, (rss, fds, mem, span, memory)) in sums {
            let per_h = |x: f64| x / span * 3600.0;
            names.insert(
                name,
                Some(Slopes {
                    rss_mb_per_h: per_h(rss),
                    fds_per_h: per_h(fds),
                    mem_mb_per_h: per_h(mem),
                    memory_mb_per_h: per_h(memory),
                }),
            );
        }
        names
    }
}

/// Growth of one process per hour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slopes {
    /// Resident set, MB per hour.
    pub rss_mb_per_h: f64,
    /// Open descriptors per hour.
    pub fds_per_h: f64,
    /// Resident private and shared memory ([`Sample::mem_mb`]), MB per hour.
    pub mem_mb_per_h: f64,
    /// Private memory and shared-memory extent ([`Sample::memory_mb`]), MB per hour.
    pub memory_mb_per_h: f64,
}

/// Least-squares slope of y over x.
fn slope(points: impl Iterator<Item = (f64, f64)> + Clone) -> f64 {
    let n = points.clone().count() as f64;
    let (sx, sy) = points
        .clone()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (num, den) = points.fold((0.0, 0.0), |(num, den), (x, y)| {
        (num + (x - mx) * (y - my), den + (x - mx) * (x - mx))
    });
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// VmRSS, RssAnon + RssShmem, RssAnon + the extent of its /dev/shm mappings (MB) and the count
/// of open descriptors of `pid`.
fn read_proc(pid: u32) -> Option<(f64, f64, f64, f64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb = |key: &str| -> Option<f64> {
        status
            .lines()
            .find_map(|l| l.strip_prefix(key))?
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .ok()
    };
    let rss = kb("VmRSS:")?;
    let mem = kb("RssAnon:")? + kb("RssShmem:").unwrap_or(0.0);
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count();
    let maps = std::fs::read_to_string(format!("/proc/{pid}/maps")).ok()?;
    let shm_bytes: usize = hawkeye_shared::shm::shm_mappings(&maps, "")
        .iter()
        .map(|m| m.end - m.start)
        .sum();
    let memory = kb("RssAnon:")? / 1024.0 + shm_bytes as f64 / (1 << 20) as f64;
    Some((rss / 1024.0, mem / 1024.0, memory, fds as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_leak_shows_as_a_slope_and_restarts_do_not() {
        let mut r = Resources::default();
        // The detector leaks 2 MB a minute in its first life (120 s) and not in its second,
        // which starts lower; the predictor lives 30 s only.
        for i in 0..=24 {
            let t = f64::from(i) * 5.0;
            r.push(
                "detector",
                10,
                Sample {
                    t_s: t,
                    rss_mb: 100.0 + t / 30.0,
                    mem_mb: 50.0,
                    memory_mb: 50.0,
                    fds: 20.0,
                },
            );
            r.push(
                "detector",
                11,
                Sample {
                    t_s: 200.0 + t,
                    rss_mb: 80.0,
                    mem_mb: 40.0,
                    memory_mb: 40.0,
                    fds: 20.0,
                },
            );
            if t <= 30.0 {
                r.push(
                    "predictor",
                    12,
                    Sample {
                        t_s: t,
                        rss_mb: 50.0 + t,
                        mem_mb: 10.0,
                        memory_mb: 10.0,
                        fds: 9.0 + t,
                    },
                );
            }
        }
        let s = r.slopes();
        let d = s["detector"].unwrap();
        // 120 MB/h over the first life's 110 s, 0 over the second's: weighted by span.
        assert!((d.rss_mb_per_h - 60.0).abs() < 1e-6, "{d:?}");
        assert!(
            d.fds_per_h.abs() < 1e-9
                && d.mem_mb_per_h.abs() < 1e-9
                && d.memory_mb_per_h.abs() < 1e-9,
            "{d:?}"
        );
        assert_eq!(s["predictor"], None, "30 s is too short to judge");
    }

    #[test]
    fn this_process_can_be_sampled() {
        let mut r = Resources::default();
        r.sample("me", std::process::id(), 0.0);
        r.sample("gone", u32::MAX - 1, 0.0);
        let me = &r.lives[&("me".to_string(), std::process::id())][0];
        assert!(me.rss_mb > 1.0 && me.fds >= 3.0, "{me:?}");
        assert!(me.mem_mb > 0.0 && me.mem_mb <= me.rss_mb, "{me:?}");
        assert!(me.memory_mb > 0.0, "{me:?}");
        assert_eq!(r.lives.len(), 1);
    }

    #[test]
    fn the_samples_are_written_one_line_each() {
        let mut r = Resources::default();
        let at = |t_s: f64, rss_mb: f64| Sample {
            t_s,
            rss_mb,
            mem_mb: rss_mb / 2.0,
            memory_mb: rss_mb / 2.0,
            fds: 7.0,
        };
        r.push("sensor", 4, at(0.5, 80.0));
        r.push("sensor", 4, at(1.5, 81.25));
        r.push("detector", 9, at(1.0, 120.0));
        let path = std::env::temp_dir().join(format!("soak-samples-{}.csv", std::process::id()));
        r.write_csv(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            [
                "process,pid,t_s,rss_mb,mem_mb,fds,memory_mb",
                "detector,9,1.00,120.000,60.000,7,60.000",
                "sensor,4,0.50,80.000,40.000,7,40.000",
                "sensor,4,1.50,81.250,40.625,7,40.625",
            ]
        );
    }
}
