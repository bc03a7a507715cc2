//! `hawkeye-predictor`: the predictor stage process: tracking, ballistics, fire control, started by `hawkeye run`.
//!
//! Exit codes: 0 after SIGINT/SIGTERM, 1 on a runtime error, 2 on a configuration error.

use hawkeye_shared::messages::StageId;

fn main() -> std::process::ExitCode {
    hawkeye_shared::stage::stage_main(StageId::Predictor, hawkeye_predictor::stage::run)
}
