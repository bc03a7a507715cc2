//! Named arena scenarios (`config/scenarios/NAME.toml`), as `bench aim --scenario` and
//! `bench rune` take them.

use anyhow::Result;
use std::path::PathBuf;

/// The file of a named scenario (`config/scenarios/NAME.toml`, looked up in the working
/// directory, then in the source tree hawkeye was built from, then next to the executable), or
/// `name` itself when it is a `.toml` path.
pub fn scenario_path(name: &str) -> Result<PathBuf> {
    if name.ends_with(".toml") {
        return Ok(PathBuf::from(name));
    }
    let file = format!("{name}.toml");
    let mut dirs = vec![
        PathBuf::from("config/scenarios"),
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/scenarios")),
    ];
    if let Ok(exe) = std::env::current_exe() {
        if let Some(root) = exe
            .parent()
            .and_then(|d| d.parent())
            .and_then(|d| d.parent())
        {
            dirs.push(root.join("config/scenarios"));
        }
    }
    if let Some(found) = dirs.iter().map(|d| d.join(&file)).find(|p| p.is_file()) {
        return Ok(found);
    }
    let known: Vec<String> = dirs
        .iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .next()
        .map(|entries| {
            let mut v: Vec<String> = entries
                .flatten()
                .filter_map(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    n.strip_suffix(".toml").map(str::to_string)
                })
                .collect();
            v.sort();
            v
        })
        .unwrap_or_default();
    anyhow::bail!(
        "no scenario {name:?} (looked for {file} in {}); known scenarios: {}; or pass a path to a .toml file",
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        known.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::scenario_path;

    #[test]
    fn named_scenarios_resolve_from_any_directory_and_unknown_ones_list_the_known() {
        // Tests run in the crate directory, where config/scenarios is not: the source tree
        // fallback finds it.
        let p = scenario_path("spin-7").unwrap();
        assert!(
            p.is_file() && p.ends_with("config/scenarios/spin-7.toml"),
            "{p:?}"
        );
        let err = scenario_path("no-such-scenario").unwrap_err().to_string();
        assert!(
            err.contains("no-such-scenario") && err.contains("spin-14"),
            "{err}"
        );
        assert_eq!(
            scenario_path("/tmp/x.toml").unwrap(),
            std::path::PathBuf::from("/tmp/x.toml")
        );
    }

    #[test]
    fn every_shipped_scenario_loads_and_the_match_ones_share_the_match_conditions() {
        let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/scenarios"));
        let mut names: Vec<std::path::PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        names.sort();
        assert!(names.len() >= 19, "{names:?}");
        let mut matches = 0;
        for p in &names {
            let cfg = hawkeye_shared::Config::load(Some(p))
                .unwrap_or_else(|e| panic!("{}: {e:#}", p.display()));
            let stem = p.file_stem().unwrap().to_string_lossy();
            if stem.starts_with("match-") {
                matches += 1;
                let s = &cfg.sim;
                assert_eq!(
                    (
                        s.dispersion_mrad,
                        s.bullet_speed_sd_m_s,
                        s.gimbal_time_constant_s
                    ),
                    (3.0, 0.5, 0.03),
                    "{stem}"
                );
                assert_eq!(s.gimbal_command_latency_ms, 5.0, "{stem}");
                assert!(
                    s.optics.bloom > 0.0 && s.optics.motion_blur_samples > 1,
                    "{stem}"
                );
                assert!(
                    s.imu_bias_deg != [0.0, 0.0] && s.imu_noise_deg > 0.02,
                    "{stem}"
                );
                assert_eq!(cfg.predictor.dispersion_mrad, 3.0, "{stem}");
            }
        }
        assert_eq!(matches, 7);
    }
}
