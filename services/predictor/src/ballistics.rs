//! Gravity ballistics: the launch pitch that puts a projectile through a point, and the flight
//! time. Horizontal distance `d` and height `h` in metres (base frame), speed m/s, g m/s².

/// Pitch (radians, positive up) and flight time (s) to hit a point `d` metres away horizontally
/// and `h` metres up: the flatter of the two parabola solutions,
/// `tan θ = (v² − √(v⁴ − g(g d² + 2 h v²))) / (g d)`. `None` when the point is out of range.
pub fn solve_pitch(d: f64, h: f64, speed: f64, g: f64) -> Option<(f64, f64)> {
    if !(d > 1e-6 && speed > 0.0 && d.is_finite() && h.is_finite()) {
        return None;
    }
    let v2 = speed * speed;
    let disc = v2 * v2 - g * (g * d * d + 2.0 * h * v2);
    if disc < 0.0 {
        return None;
    }
    let pitch = ((v2 - disc.sqrt()) / (g * d)).atan();
    let t = d / (speed * pitch.cos());
    Some((pitch, t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_solution_lands_on_the_point() {
        for (d, h) in [(3.0, 0.0), (6.0, -0.4), (2.0, 0.5), (8.0, 1.0)] {
            let (pitch, t) = solve_pitch(d, h, 25.0, 9.8).unwrap();
            let x = 25.0 * pitch.cos() * t;
            let z = 25.0 * pitch.sin() * t - 0.5 * 9.8 * t * t;
            assert!((x - d).abs() < 1e-9 && (z - h).abs() < 1e-9, "d={d} h={h}");
        }
    }

    #[test]
    fn gravity_makes_the_barrel_point_above_the_target() {
        let (pitch, _) = solve_pitch(5.0, 0.0, 16.0, 9.8).unwrap();
        assert!(pitch > 0.09, "{pitch}");
    }

    #[test]
    fn out_of_range_and_bad_input_give_none() {
        assert!(solve_pitch(100.0, 0.0, 10.0, 9.8).is_none());
        assert!(solve_pitch(f64::NAN, 0.0, 25.0, 9.8).is_none());
        assert!(solve_pitch(0.0, 1.0, 25.0, 9.8).is_none());
    }
}
