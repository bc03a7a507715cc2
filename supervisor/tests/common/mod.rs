//! What the calibrate tests share: the binary, the fixed board, the true mount and the small
//! camera of the sweeps. (Each test file uses some of it.)
#![allow(dead_code)]

use hawkeye_calibrate::board::{BoardKind, Pattern};
use hawkeye_calibrate::synth::SynthCamera;
use hawkeye_shared::config::ExtrinsicsConfig;
use std::process::Command;

/// The `hawkeye` binary under test.
pub fn hawkeye() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hawkeye"))
}

/// The hand-eye and timing board: 11 × 8 inner corners of 40 mm, fixed about 1.6 m ahead.
pub const FIXED_BOARD: Pattern = Pattern {
    kind: BoardKind::Chessboard,
    cols: 11,
    rows: 8,
    square_m: 0.04,
};

/// The camera's true mount on the gimbal.
pub const MOUNT: ExtrinsicsConfig = ExtrinsicsConfig {
    rotation_rpy_deg: [0.6, -0.4, 0.9],
    translation_m: [0.09, -0.01, 0.045],
};

/// A small camera, so a sweep's views render and are searched quickly.
pub const SWEEP_CAM: SynthCamera = SynthCamera {
    width: 640,
    height: 480,
    fx: 640.0,
    fy: 642.0,
    cx: 322.0,
    cy: 238.0,
    dist: [-0.1, 0.05, 0.0004, -0.0002, 0.0],
};
