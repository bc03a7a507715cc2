//! The power rune (能量机关) as the rules define it: geometry of the face and the rotation law.
//! One definition for the simulator, the detector and the predictor. Metres, radians, seconds.

/// Number of arms (and targets) of the rune.
pub const ARM_COUNT: usize = 5;
/// Distance from the rotation centre (the "R" logo) to each target centre, metres.
pub const TARGET_RADIUS_M: f64 = 0.7;
/// Outer radius of a target's lit ring (also the hit radius), metres.
pub const TARGET_OUTER_M: f64 = 0.15;
/// Inner radius of a target's outer lit ring (the ring spans this to [`TARGET_OUTER_M`]), metres.
pub const TARGET_RING_INNER_M: f64 = 0.12;
/// Side of the square "R" logo at the rotation centre, metres.
pub const LOGO_SIDE_M: f64 = 0.08;
/// Speed of the small rune, rad/s (unsigned).
pub const SMALL_SPEED_RAD_S: f64 = std::f64::consts::PI / 3.0;
/// Big rune: `spd = a·sin(ωt + φ) + BIG_SPEED_SUM − a`, rad/s.
pub const BIG_SPEED_SUM: f64 = 2.090;
/// Big rune: range of the amplitude `a`, rad/s.
pub const BIG_A_RANGE: (f64, f64) = (0.780, 1.045);
/// Big rune: range of the angular frequency `ω`, rad/s.
pub const BIG_OMEGA_RANGE: (f64, f64) = (1.884, 2.000);
