//! Writes the 15 views of a 9 × 6 chessboard (3 cm squares) rendered through
//! [`SynthCamera::TEST`] as PNG files into a folder, to try `hawkeye calibrate camera` without
//! a camera:
//!
//! ```sh
//! cargo run --release -p hawkeye-calibrate --example render_views -- /tmp/views
//! hawkeye calibrate camera --images /tmp/views --cols 9 --rows 6 --square-m 0.03 --plot cal.png
//! ```

use hawkeye_calibrate::board::{BoardKind, Pattern};
use hawkeye_calibrate::synth::{self, SynthCamera};

fn main() -> std::io::Result<()> {
    let dir = std::env::args_os()
        .nth(1)
        .map(std::path::PathBuf::from)
        .ok_or_else(|| std::io::Error::other("usage: render_views OUT_DIR"))?;
    std::fs::create_dir_all(&dir)?;
    let pattern = Pattern {
        kind: BoardKind::Chessboard,
        cols: 9,
        rows: 6,
        square_m: 0.03,
    };
    for (i, (r, t)) in synth::standard_poses(&pattern).iter().enumerate() {
        let img = synth::render(&SynthCamera::TEST, &pattern, r, *t, i as u64 + 1);
        synth::save_png(&img, &dir.join(format!("view-{i:02}.png")))?;
    }
    println!("15 views in {}", dir.display());
    Ok(())
}
