// `hawkeye set KEY VALUE` on any key and value text (typed by a user, or sent over the control
// socket), and the properties it must keep. Included (`include!`) by
// fuzz_targets/live_value.rs and by shared-types/tests/fuzz_corpus.rs.

/// Splits `data` (when it is UTF-8) at its first newline into a key and a value and sets it on
/// the default config with [`live::with_value`]: a config or a typed [`SetError`], never a
/// panic; a config it returns passes the file's own checks (loads from its printout).
///
/// [`live::with_value`]: hawkeye_shared::config::live::with_value
/// [`SetError`]: hawkeye_shared::config::live::SetError
pub fn check_live_value(data: &[u8]) {
    use hawkeye_shared::config::live;
    use hawkeye_shared::Config;
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (key, value) = text.split_once('\n').unwrap_or((text, ""));
    if let Ok(cfg) = live::with_value(&Config::default(), key, value) {
        let printed = cfg.to_toml();
        Config::from_toml_str(&printed, "printed").unwrap_or_else(|e| {
            panic!("set {key:?} = {value:?} gave a config its own checks refuse: {e}")
        });
    }
}
