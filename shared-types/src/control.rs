//! The control protocol of a running supervisor (`hawkeye status`, `restart`, `stop`,
//! `params`, `set`): one JSON request line per connection, one JSON reply line back. The
//! socket, its permissions and the replies live with the supervisor; the request's form lives
//! here, where the CLI, the soak and the fuzz target share it.

use serde::{Deserialize, Serialize};

/// Longest request line accepted, bytes.
pub const MAX_REQUEST_BYTES: usize = 4096;

/// A control request: `{"cmd":"status"}`, `{"cmd":"restart","stage":"detector"}`, ...
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "lowercase")]
pub enum Request {
    /// Report the stages.
    Status,
    /// Restart one stage.
    Restart {
        /// Stage name.
        stage: String,
    },
    /// Stop the pipeline.
    Stop,
    /// List the parameters with their values (`hawkeye params`).
    Params {
        /// Only the keys this stage reads.
        #[serde(default)]
        stage: Option<String>,
    },
    /// Change a live parameter (`hawkeye set KEY VALUE`).
    Set {
        /// Dotted key.
        key: String,
        /// The value as the config file writes it.
        value: String,
    },
    /// Write the live values not yet saved into the config file (`hawkeye set --save`).
    Save,
}

/// Decodes one request line (surrounding whitespace ignored). The error is the reply's text:
/// the line as received and what is wrong with it.
pub fn parse_request(line: &str) -> Result<Request, String> {
    serde_json::from_str::<Request>(line.trim())
        .map_err(|e| format!("malformed request {line:?}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_decodes_or_names_the_line_and_the_fault() {
        assert_eq!(
            parse_request(" {\"cmd\":\"restart\",\"stage\":\"sensor\"} "),
            Ok(Request::Restart {
                stage: "sensor".into()
            })
        );
        let e = parse_request("{\"cmd\":\"reboot\"}").unwrap_err();
        assert!(
            e.starts_with(
                "malformed request \"{\\\"cmd\\\":\\\"reboot\\\"}\": unknown variant `reboot`"
            ),
            "{e}"
        );
    }
}
