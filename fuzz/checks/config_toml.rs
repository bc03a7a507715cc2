// The configuration loader on any text, and the properties it must keep. Included
// (`include!`) by fuzz_targets/config_toml.rs and by shared-types/tests/fuzz_corpus.rs, which
// replays the committed corpus and regressions on stable.

/// Loads `data` (when it is UTF-8) as a config file with [`Config::from_toml_str`], the
/// loader behind `hawkeye run --config`: it returns a config or a typed [`ConfigError`],
/// never panics. A config it accepts must load again from its own printout
/// ([`Config::to_toml`], what `hawkeye config show` prints) to the same values.
///
/// [`Config::from_toml_str`]: hawkeye_shared::Config::from_toml_str
/// [`ConfigError`]: hawkeye_shared::config::ConfigError
/// [`Config::to_toml`]: hawkeye_shared::Config::to_toml
pub fn check_config_toml(data: &[u8]) {
    use hawkeye_shared::Config;
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = Config::from_toml_str(text, "fuzz.toml") {
        let printed = cfg.to_toml();
        let again = Config::from_toml_str(&printed, "printed").unwrap_or_else(|e| {
            panic!("an accepted config does not reload from its printout: {e}\n{printed}")
        });
        assert_eq!(again.to_toml(), printed);
    }
}
