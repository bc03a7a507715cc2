//! The soak's fault schedule: which faults, how many, in what seeded order.

use hawkeye_shared::messages::StageId;
use hawkeye_shared::rng::SplitMix64;

/// One fault the soak injects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// SIGKILL of a stage (a crash).
    Kill(StageId),
    /// SIGSTOP of a stage (a hang: only its missed heartbeat tells).
    Stop(StageId),
    /// A stage that dies again as soon as it is back, [`CRASH_LOOP_KILLS`] times.
    CrashLoop(StageId),
    /// SIGKILL of the supervisor, then a fresh `hawkeye run` (what systemd does).
    SupervisorKill,
    /// The MCU's pty closed (the USB adapter pulled) and opened again after a pause.
    SerialReopen,
    /// A burst of random bytes on the MCU → host line.
    SerialGarbage,
    /// IMU samples with NaN attitude and rates (valid frames, valid CRCs).
    ImuNan,
    /// IMU samples with absurd finite values.
    ImuAbsurd,
    /// CPU hogs beside the pipeline for a few seconds.
    CpuHog,
    /// The GenICam camera frozen (SIGSTOP of the simulator) for a second.
    CameraStall,
    /// The GenICam camera gone (the simulator killed) and back a second later.
    CameraGone,
    /// /dev/shm (the soak's private one) filled to the last page and a stage killed: it
    /// cannot start again until the space is freed, a little later.
    ShmFull(StageId),
}

/// Kills of one crash loop.
pub const CRASH_LOOP_KILLS: u32 = 5;

impl Fault {
    /// The kind as the report names it: `kill_detector`, `stop_sensor`, `crash_loop`, ...
    pub fn kind(self) -> String {
        match self {
            Fault::Kill(s) => format!("kill_{}", s.name()),
            Fault::Stop(s) => format!("stop_{}", s.name()),
            Fault::CrashLoop(_) => "crash_loop".into(),
            Fault::SupervisorKill => "supervisor_kill".into(),
            Fault::SerialReopen => "serial_reopen".into(),
            Fault::SerialGarbage => "serial_garbage".into(),
            Fault::ImuNan => "imu_nan".into(),
            Fault::ImuAbsurd => "imu_absurd".into(),
            Fault::CpuHog => "cpu_hog".into(),
            Fault::CameraStall => "camera_stall".into(),
            Fault::CameraGone => "camera_gone".into(),
            Fault::ShmFull(_) => "shm_full".into(),
        }
    }

    /// The stage the fault takes down, if it takes one down.
    pub fn stage_down(self) -> Option<StageId> {
        match self {
            Fault::Kill(s) | Fault::Stop(s) | Fault::CrashLoop(s) | Fault::ShmFull(s) => Some(s),
            _ => None,
        }
    }

    /// True for faults of the sensor itself (its process, its link, its camera, the whole
    /// tree): frames it loses then are expected.
    pub fn hits_the_sensor(self) -> bool {
        matches!(
            self,
            Fault::Kill(StageId::Sensor)
                | Fault::Stop(StageId::Sensor)
                | Fault::CrashLoop(StageId::Sensor)
                | Fault::ShmFull(StageId::Sensor)
                | Fault::SupervisorKill
                | Fault::CameraStall
                | Fault::CameraGone
        )
    }
}

/// Draws one fault of a kind (the stage, where it has one).
type Draw = fn(&mut SplitMix64) -> Fault;

/// Faults per 30 minutes: at least 100 kills and 100 stops of random stages, then the rest.
const PER_30_MIN: [(u32, Draw); 9] = [
    (102, |r| Fault::Kill(random_stage(r))),
    (102, |r| Fault::Stop(random_stage(r))),
    (3, |r| Fault::CrashLoop(random_stage(r))),
    (4, |_| Fault::SupervisorKill),
    (10, |_| Fault::SerialReopen),
    (15, |_| Fault::SerialGarbage),
    (15, |_| Fault::ImuNan),
    (10, |_| Fault::ImuAbsurd),
    (6, |_| Fault::CpuHog),
];

/// Camera faults per 30 minutes, with a GenICam camera.
const CAMERA_PER_30_MIN: [(u32, Draw); 2] =
    [(10, |_| Fault::CameraStall), (10, |_| Fault::CameraGone)];

/// Full-/dev/shm faults per 30 minutes, with a private /dev/shm to fill.
const SHM_PER_30_MIN: [(u32, Draw); 1] = [(5, |r| Fault::ShmFull(random_stage(r)))];

/// What a soak has to fault beyond the pipeline's processes and its MCU link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Extras {
    /// A GenICam camera (the GigE simulator): stalls and disappearances.
    pub camera: bool,
    /// A private /dev/shm that may be filled.
    pub shm: bool,
}

fn random_stage(r: &mut SplitMix64) -> StageId {
    StageId::ALL[r.below(3) as usize]
}

/// The faults of a soak of `minutes`, in a seeded random order: the 30-minute counts scaled,
/// at least one of each kind; the camera's and the full /dev/shm only with `extras` to fault.
pub fn schedule(minutes: f64, seed: u64, extras: Extras) -> Vec<Fault> {
    let mut r = SplitMix64(seed);
    let mut faults = Vec::new();
    let kinds = PER_30_MIN
        .iter()
        .chain(CAMERA_PER_30_MIN.iter().filter(|_| extras.camera))
        .chain(SHM_PER_30_MIN.iter().filter(|_| extras.shm));
    for &(count, make) in kinds {
        let n = ((f64::from(count) * minutes / 30.0).round() as u32).max(1);
        faults.extend((0..n).map(|_| make(&mut r)));
    }
    // Fisher–Yates with the same generator.
    for i in (1..faults.len()).rev() {
        let j = r.below(i as u64 + 1) as usize;
        faults.swap(i, j);
    }
    faults
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_default_soak_has_a_hundred_kills_and_stops_and_every_kind() {
        let plan = schedule(30.0, 1, Extras::default());
        let kills = plan.iter().filter(|f| matches!(f, Fault::Kill(_))).count();
        let stops = plan.iter().filter(|f| matches!(f, Fault::Stop(_))).count();
        assert!(kills >= 100 && stops >= 100, "{kills} kills, {stops} stops");
        for s in StageId::ALL {
            assert!(plan.contains(&Fault::Kill(s)), "no kill of {}", s.name());
        }
        let short = schedule(1.0, 1, Extras::default());
        let kinds: std::collections::BTreeSet<String> = short
            .iter()
            .map(|f| match f {
                Fault::Kill(_) => "kill".into(),
                Fault::Stop(_) => "stop".into(),
                f => f.kind(),
            })
            .collect();
        assert_eq!(kinds.len(), 9, "{kinds:?}");
        let camera = Extras {
            camera: true,
            shm: false,
        };
        let with_camera = schedule(1.0, 1, camera);
        assert!(
            with_camera.contains(&Fault::CameraStall) && with_camera.contains(&Fault::CameraGone)
        );
        assert!(!short.contains(&Fault::CameraGone));
        let shm = Extras {
            camera: false,
            shm: true,
        };
        let full = |p: &[Fault]| p.iter().filter(|f| matches!(f, Fault::ShmFull(_))).count();
        assert_eq!(full(&schedule(30.0, 1, shm)), 5);
        assert_eq!(full(&schedule(1.0, 1, shm)), 1);
        assert_eq!(full(&with_camera) + full(&plan), 0);
    }

    #[test]
    fn the_schedule_is_the_seeds() {
        let all = Extras {
            camera: true,
            shm: true,
        };
        assert_eq!(schedule(5.0, 42, all), schedule(5.0, 42, all));
        let none = Extras::default();
        assert_ne!(schedule(5.0, 42, none), schedule(5.0, 43, none));
    }
}
