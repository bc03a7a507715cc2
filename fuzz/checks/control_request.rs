// A control-socket request line (bytes from any local process of the pipeline's user) and the
// properties its decoding must keep. Included (`include!`) by fuzz_targets/control_request.rs
// and by shared-types/tests/fuzz_corpus.rs.

/// Decodes `data` as the supervisor does (lossy UTF-8, up to the first newline, at most
/// `MAX_REQUEST_BYTES`) with [`parse_request`]: a request or an error naming the line, never a
/// panic. A request re-encodes to a line that decodes to the same request; its stage name,
/// when it has one, is looked up as the supervisor looks it up; a `set` goes through
/// [`live::with_value`] on the default config and yields a config or a typed refusal, as
/// `hawkeye set` would.
///
/// [`parse_request`]: hawkeye_shared::control::parse_request
/// [`live::with_value`]: hawkeye_shared::config::live::with_value
pub fn check_control_request(data: &[u8]) {
    use hawkeye_shared::config::live;
    use hawkeye_shared::control::{parse_request, Request, MAX_REQUEST_BYTES};
    use hawkeye_shared::messages::StageId;
    use hawkeye_shared::Config;

    let end = data.iter().position(|&b| b == b'\n').unwrap_or(data.len());
    let bytes = &data[..end.min(MAX_REQUEST_BYTES)];
    let line = String::from_utf8_lossy(bytes);
    match parse_request(&line) {
        Ok(req) => {
            let wire = serde_json::to_string(&req).expect("a request encodes");
            assert_eq!(parse_request(&wire).as_ref(), Ok(&req), "{wire}");
            match &req {
                Request::Restart { stage } | Request::Params { stage: Some(stage) } => {
                    let _ = StageId::from_name(stage);
                }
                Request::Set { key, value } => {
                    let _ = live::with_value(&Config::default(), key, value);
                }
                _ => {}
            }
        }
        Err(e) => assert!(e.starts_with("malformed request "), "{e}"),
    }
}
