//! How a replay's detections and aim commands differ from the recorded ones, frame by frame:
//! what `hawkeye replay FILE --config new.toml --compare` reports, the way a team tries a
//! parameter on last match's footage.
//!
//! Plates are paired by their centre (the mean of the four light-bar ends): a replayed plate
//! within [`MATCH_PX`] of a recorded one of the same colour is the same plate, found again; the
//! others are plates the new configuration lost or newly found. Commands are paired by frame.

use hawkeye_shared::messages::{track_state, AimCommand, Armor, ArmorList};
use serde::Serialize;

/// Largest centre distance, pixels, at which a replayed plate is the recorded one.
pub const MATCH_PX: f32 = 8.0;
/// Frames whose detections or fire decision changed that the report names.
pub const NAMED_FRAMES: usize = 20;

/// Detections compared.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PlateChanges {
    /// Frames with a recorded and a replayed list.
    pub frames: u64,
    /// Of those, frames whose plates or labels differ.
    pub frames_changed: u64,
    /// Plates in the recorded lists of those frames.
    pub plates_recorded: u64,
    /// Plates in the replayed lists.
    pub plates_replayed: u64,
    /// Recorded plates found again.
    pub plates_kept: u64,
    /// Recorded plates the replay did not find.
    pub plates_lost: u64,
    /// Replayed plates the recording did not have.
    pub plates_new: u64,
    /// Plates found again with another number.
    pub labels_changed: u64,
    /// Median centre shift of the plates found again, pixels.
    pub center_shift_px_p50: f32,
}

/// Aim commands compared.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct AimChanges {
    /// Frames with a recorded and a replayed command.
    pub commands: u64,
    /// Recorded commands that fired.
    pub fire_recorded: u64,
    /// Replayed commands that fired.
    pub fire_replayed: u64,
    /// Frames that fire now and did not.
    pub fire_started: u64,
    /// Frames that fired and do not now.
    pub fire_stopped: u64,
    /// Frames whose target label changed.
    pub target_changed: u64,
    /// Frames tracked in one and lost in the other.
    pub tracking_changed: u64,
    /// Yaw difference of frames tracked in both: median and 95th percentile, milliradians.
    pub yaw_diff_mrad_p50: f32,
    /// See `yaw_diff_mrad_p50`.
    pub yaw_diff_mrad_p95: f32,
    /// Pitch difference of frames tracked in both, milliradians.
    pub pitch_diff_mrad_p50: f32,
    /// See `pitch_diff_mrad_p50`.
    pub pitch_diff_mrad_p95: f32,
}

/// The whole comparison, as `replay --json` prints it under `changes`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Changes {
    /// Detections.
    pub plates: PlateChanges,
    /// Commands.
    pub aim: AimChanges,
    /// The first [`NAMED_FRAMES`] frames whose plates changed, by sequence number.
    pub frames_with_plate_changes: Vec<u64>,
    /// The first [`NAMED_FRAMES`] frames whose fire decision changed.
    pub frames_with_fire_changes: Vec<u64>,
}

/// Collects [`Changes`] as pairs arrive.
#[derive(Debug, Default)]
pub struct Comparer {
    c: Changes,
    shifts: Vec<f32>,
    yaw: Vec<f32>,
    pitch: Vec<f32>,
}

fn center(a: &Armor) -> [f32; 2] {
    let mut c = [0.0; 2];
    for p in &a.corners {
        c[0] += p[0] / 4.0;
        c[1] += p[1] / 4.0;
    }
    c
}

fn valid(l: &ArmorList) -> &[Armor] {
    &l.armors[..(l.count as usize).min(l.armors.len())]
}

fn quantile(v: &mut [f32], q: f64) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn name(list: &mut Vec<u64>, seq: u64) {
    if list.len() < NAMED_FRAMES {
        list.push(seq);
    }
}

impl Comparer {
    /// A frame's recorded and replayed lists.
    pub fn lists(&mut self, recorded: &ArmorList, replayed: &ArmorList) {
        let p = &mut self.c.plates;
        p.frames += 1;
        let (rec, rep) = (valid(recorded), valid(replayed));
        p.plates_recorded += rec.len() as u64;
        p.plates_replayed += rep.len() as u64;
        let mut taken = vec![false; rep.len()];
        let mut changed = false;
        for r in rec {
            let cr = center(r);
            let best = rep
                .iter()
                .enumerate()
                .filter(|(i, x)| !taken[*i] && x.color == r.color)
                .map(|(i, x)| {
                    let c = center(x);
                    (i, ((c[0] - cr[0]).powi(2) + (c[1] - cr[1]).powi(2)).sqrt())
                })
                .filter(|(_, d)| *d <= MATCH_PX)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match best {
                Some((i, d)) => {
                    taken[i] = true;
                    p.plates_kept += 1;
                    self.shifts.push(d);
                    if rep[i].label != r.label {
                        p.labels_changed += 1;
                        changed = true;
                    }
                }
                None => {
                    p.plates_lost += 1;
                    changed = true;
                }
            }
        }
        let new = taken.iter().filter(|t| !**t).count() as u64;
        p.plates_new += new;
        if changed || new > 0 {
            p.frames_changed += 1;
            name(&mut self.c.frames_with_plate_changes, recorded.frame_seq);
        }
    }

    /// A frame's recorded and replayed aim commands.
    pub fn commands(&mut self, recorded: &AimCommand, replayed: &AimCommand) {
        let a = &mut self.c.aim;
        a.commands += 1;
        let (fr, fp) = (recorded.fire != 0, replayed.fire != 0);
        a.fire_recorded += u64::from(fr);
        a.fire_replayed += u64::from(fp);
        a.fire_started += u64::from(fp && !fr);
        a.fire_stopped += u64::from(fr && !fp);
        if fr != fp {
            name(&mut self.c.frames_with_fire_changes, recorded.frame_seq);
        }
        a.target_changed += u64::from(recorded.target != replayed.target);
        let (tr, tp) = (
            recorded.track_state != track_state::LOST,
            replayed.track_state != track_state::LOST,
        );
        if tr != tp {
            a.tracking_changed += 1;
        } else if tr {
            let wrap = |d: f32| {
                (d + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
            };
            self.yaw
                .push(wrap(replayed.yaw - recorded.yaw).abs() * 1000.0);
            self.pitch
                .push((replayed.pitch - recorded.pitch).abs() * 1000.0);
        }
    }

    /// The comparison so far.
    pub fn changes(&mut self) -> Changes {
        let mut c = self.c.clone();
        c.plates.center_shift_px_p50 = quantile(&mut self.shifts, 0.5);
        c.aim.yaw_diff_mrad_p50 = quantile(&mut self.yaw, 0.5);
        c.aim.yaw_diff_mrad_p95 = quantile(&mut self.yaw, 0.95);
        c.aim.pitch_diff_mrad_p50 = quantile(&mut self.pitch, 0.5);
        c.aim.pitch_diff_mrad_p95 = quantile(&mut self.pitch, 0.95);
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plate(x: f32, y: f32, label: u8, color: u8) -> Armor {
        Armor {
            corners: [
                [x - 10.0, y - 5.0],
                [x - 10.0, y + 5.0],
                [x + 10.0, y + 5.0],
                [x + 10.0, y - 5.0],
            ],
            label,
            color,
            ..Armor::default()
        }
    }

    fn list(seq: u64, plates: &[Armor]) -> ArmorList {
        let mut l = ArmorList {
            frame_seq: seq,
            count: plates.len() as u32,
            ..ArmorList::default()
        };
        l.armors[..plates.len()].copy_from_slice(plates);
        l
    }

    #[test]
    fn plates_are_paired_by_centre_and_colour_and_the_rest_counted_lost_or_new() {
        let mut c = Comparer::default();
        // Frame 1: the same two plates, one shifted 3 px.
        c.lists(
            &list(1, &[plate(100.0, 100.0, 3, 1), plate(300.0, 100.0, 4, 1)]),
            &list(1, &[plate(303.0, 100.0, 4, 1), plate(100.0, 100.0, 3, 1)]),
        );
        // Frame 2: one relabelled, one lost, a red one found where a blue one was (not it).
        c.lists(
            &list(2, &[plate(100.0, 100.0, 3, 1), plate(300.0, 100.0, 4, 1)]),
            &list(2, &[plate(100.0, 101.0, 5, 1), plate(300.0, 100.0, 4, 0)]),
        );
        // Frame 3: a plate 20 px away is not the recorded one.
        c.lists(
            &list(3, &[plate(100.0, 100.0, 3, 1)]),
            &list(3, &[plate(120.0, 100.0, 3, 1)]),
        );
        let ch = c.changes();
        let p = &ch.plates;
        assert_eq!((p.frames, p.frames_changed), (3, 2));
        assert_eq!((p.plates_recorded, p.plates_replayed), (5, 5));
        assert_eq!((p.plates_kept, p.plates_lost, p.plates_new), (3, 2, 2));
        assert_eq!(p.labels_changed, 1);
        assert!(
            (p.center_shift_px_p50 - 1.0).abs() < 1e-6,
            "{}",
            p.center_shift_px_p50
        );
        assert_eq!(ch.frames_with_plate_changes, [2, 3]);
    }

    #[test]
    fn fire_flips_target_changes_and_aim_differences_are_counted() {
        let mut c = Comparer::default();
        let cmd = |seq, fire, target, yaw: f32, state| AimCommand {
            frame_seq: seq,
            fire,
            target,
            yaw,
            pitch: 0.01,
            track_state: state,
            ..AimCommand::default()
        };
        let t = track_state::TRACKING;
        c.commands(&cmd(1, 1, 3, 0.5, t), &cmd(1, 1, 3, 0.502, t));
        c.commands(&cmd(2, 1, 3, 0.5, t), &cmd(2, 0, 3, 0.5, t));
        c.commands(&cmd(3, 0, 3, 0.5, t), &cmd(3, 1, 4, 0.5, t));
        c.commands(&cmd(4, 0, 3, 0.5, t), &cmd(4, 0, 0, 0.0, track_state::LOST));
        // Across ±π the yaw difference is the short way round.
        c.commands(&cmd(5, 0, 3, 3.1, t), &cmd(5, 0, 3, -3.1, t));
        let ch = c.changes();
        let a = &ch.aim;
        assert_eq!(a.commands, 5);
        assert_eq!((a.fire_recorded, a.fire_replayed), (2, 2));
        assert_eq!((a.fire_started, a.fire_stopped), (1, 1));
        assert_eq!((a.target_changed, a.tracking_changed), (2, 1));
        assert_eq!(ch.frames_with_fire_changes, [2, 3]);
        // 3.1 and −3.1 rad are 2π − 6.2 ≈ 83 mrad apart the short way, not 6200.
        assert!((a.yaw_diff_mrad_p95 - 83.19).abs() < 0.1, "{a:?}");
        assert!((a.yaw_diff_mrad_p50 - 2.0).abs() < 0.01, "{a:?}");
        assert!(a.pitch_diff_mrad_p95 < 1e-3);
    }
}
