//! Prints the offline rune-predictor figures: `cargo run --release -p hawkeye-predictor --example
//! rune_eval [trials]`.
use hawkeye_predictor::rune::{eval, EvalConfig, RuneKind};

fn main() {
    let trials = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    for (kind, noise, switches) in [
        (RuneKind::Small, 1.0, true),
        (RuneKind::Big, 0.3, false),
        (RuneKind::Big, 0.5, true),
        (RuneKind::Big, 1.0, true),
    ] {
        let s = eval(&EvalConfig {
            kind,
            trials,
            noise_deg: noise,
            switches,
            ..EvalConfig::default()
        });
        println!(
            "{kind:?} noise {noise} deg, switches {switches}, {trials} trials x 10 s at 100 Hz:"
        );
        println!(
            "  fit ms p50 {:.3} p95 {:.3} ({} samples), refit ms p50 {:.3}",
            s.fit_ms_p50, s.fit_ms_p95, s.fit_samples_p50, s.refit_ms_p50
        );
        println!(
            "  first fit: a err p95 {:.4}, w err p95 {:.4}; end: a err p95 {:.5}, w err p95 {:.5}",
            s.a_err_first_p95, s.w_err_first_p95, s.a_err_p95, s.w_err_p95
        );
        println!(
            "  ready s p50 {:.2}; converge s p50 {:.2} p95 {:.2}; not converged {}, wrong direction {}",
            s.ready_s_p50, s.converge_s_p50, s.converge_s_p95, s.not_converged, s.wrong_direction
        );
        println!(
            "  1 s ahead err deg (while ready) p50 {:.3} p95 {:.3} p99 {:.3}",
            s.ahead_1s_err_deg_p50, s.ahead_1s_err_deg_p95, s.ahead_1s_err_deg_p99
        );
    }
}
