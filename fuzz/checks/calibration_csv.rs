// The CSV files the calibration commands read (`calibrate hand-eye --attitudes`, `calibrate
// timing --frames` and `--imu`: written by a team's own MCU logger or by hand) and the
// properties their parsers must keep. Included (`include!`) by
// fuzz_targets/calibration_csv.rs and by calibrate/tests/fuzz_corpus.rs.

/// `data[0]` picks the file (attitudes, frames, IMU), the rest is its text (UTF-8, or
/// nothing). Parsed with the command's own parser: rows or an error naming the file and the
/// line, never a panic. Every attitude read is a unit quaternion and every time finite; an
/// IMU track answers at each of its stamps with that sample's attitude, between two stamps
/// with a unit quaternion or nothing, and its smoothed copy keeps its stamps.
pub fn check_calibration_csv(data: &[u8]) {
    use hawkeye_calibrate::{pairs, timing};

    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    let path = std::path::Path::new("fuzzed.csv");
    let unit = |q: &nalgebra::UnitQuaternion<f64>| {
        let n = q.as_ref().coords.norm();
        assert!((n - 1.0).abs() < 1e-6, "{q:?} has norm {n}");
    };
    let named = |e: &dyn std::fmt::Display| {
        let e = e.to_string();
        assert!(e.contains("fuzzed.csv"), "the error does not name the file: {e}");
    };
    match which % 3 {
        0 => match pairs::parse_attitudes(text, path) {
            Ok(rows) => {
                for a in &rows {
                    unit(&a.gimbal_to_base);
                    assert!(a.rate_rad_s.is_none_or(f64::is_finite), "{a:?}");
                }
            }
            Err(e) => named(&e),
        },
        1 => match timing::parse_frames(text, path) {
            Ok(rows) => assert!(rows.iter().all(|(_, t)| t.is_finite()), "{rows:?}"),
            Err(e) => named(&e),
        },
        _ => match timing::parse_imu(text, path, 0.05) {
            Ok(track) => {
                let s = track.samples();
                for w in s.windows(2) {
                    assert!(w[0].t_s < w[1].t_s, "not in time order: {w:?}");
                    let mid = w[0].t_s + (w[1].t_s - w[0].t_s) / 2.0;
                    if let Some(q) = track.attitude_at(mid) {
                        unit(&q);
                    }
                }
                for x in s {
                    let q = track.attitude_at(x.t_s).expect("an attitude at a sample's stamp");
                    unit(&q);
                    assert!(q.angle_to(&x.gimbal_to_base) < 1e-6, "{x:?} read back as {q:?}");
                }
                let smooth = track.smoothed(2);
                assert_eq!(smooth.samples().len(), s.len());
                smooth.samples().iter().for_each(|x| unit(&x.gimbal_to_base));
            }
            Err(e) => named(&e),
        },
    }
}
