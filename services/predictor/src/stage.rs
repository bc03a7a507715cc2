//! The predictor stage loop: one aim command per armor list.

use crate::predictor::Predictor;
use anyhow::{Context, Result};
use hawkeye_shared::clock::monotonic_ns;
use hawkeye_shared::messages::{counter, frame_flags, track_state, AimCommand, ArmorList};
use hawkeye_shared::services::{self, names};
use hawkeye_shared::stage::StageRuntime;
use std::time::Duration;

/// Runs the predictor until SIGINT/SIGTERM.
pub fn run(rt: &mut StageRuntime) -> Result<()> {
    let node = &rt.node;
    let lists = services::armors_service(node)?
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .context("creating the detector/armors subscriber")?;
    let list_event = services::wakeup_event(node, names::DETECTOR_ARMORS)?
        .listener_builder()
        .create()
        .context("creating the detector/armors listener")?;
    let aims = services::aim_service(node)?
        .publisher_builder()
        .create()
        .context("creating the predictor/aim publisher")?;
    let aim_event = services::wakeup_event(node, names::PREDICTOR_AIM)?
        .notifier_builder()
        .create()
        .context("creating the predictor/aim notifier")?;
    let predictor = std::cell::RefCell::new(Predictor::new(&rt.config));
    let mut warned = false;
    // What was last said of a silent input (stopped: true, coasting: false) and when: a change
    // is logged at once, the same again only a second later (a detector that trickles out
    // stale lists makes the predictor stop after each one).
    let mut said: Option<(bool, u64)> = None;
    let publish = |rt: &mut StageRuntime, cmd: AimCommand| match aims.send_copy(cmd) {
        Ok(_) => {
            let _ = aim_event.notify();
            rt.count(counter::OUTPUTS, 1);
        }
        Err(e) => {
            rt.count(counter::ERRORS, 1);
            tracing::warn!("cannot publish aim command: {e}");
        }
    };
    tracing::info!("predictor ready");
    let on_lists = |rt: &mut StageRuntime| {
        let mut predictor = predictor.borrow_mut();
        while let Ok(Some(sample)) = lists.receive() {
            let start = monotonic_ns();
            let list = *sample.payload();
            drop(sample);
            rt.count(counter::INPUTS, 1);
            // Live parameters change between lists, never within one.
            if rt.take_live_params() {
                predictor.set_live(&rt.config.predictor);
            }
            let (mut cmd, rejection) = predictor.update(&list, aim_instant(&list, start));
            if let Some(why) = rejection {
                rt.count(counter::REJECTED, 1);
                if !warned {
                    tracing::warn!(
                        "frame {}: unusable input ({why:?}); holding aim",
                        list.frame_seq
                    );
                    warned = true;
                }
            }
            cmd.stamps.predictor_start_ns = start;
            cmd.stamps.predictor_end_ns = monotonic_ns();
            publish(rt, cmd);
        }
    };
    // Between lists: coast the tracks through a silent input, then stop (Predictor::coast).
    let on_tick = |rt: &mut StageRuntime| {
        let start = monotonic_ns();
        let Some(mut cmd) = predictor.borrow_mut().coast(start) else {
            return;
        };
        let stop = cmd.track_state == track_state::LOST;
        if said.is_none_or(|(s, at)| s != stop || start.saturating_sub(at) >= 1_000_000_000) {
            said = Some((stop, start));
            tracing::warn!(
                "no armor list since frame {}: {}",
                cmd.frame_seq,
                if stop {
                    "aim stopped (fire 0, track lost) until lists return"
                } else {
                    "coasting the tracks (predictor.coast_ms)"
                }
            );
        }
        cmd.stamps.predictor_start_ns = start;
        cmd.stamps.predictor_end_ns = monotonic_ns();
        publish(rt, cmd);
    };
    rt.run_on_events_ticking(&list_event, COAST_TICK, on_lists, on_tick)?;
    Ok(())
}

/// How often the predictor looks at a silent input (no armor list) to coast or stop, the
/// rate of coast commands: one frame interval at 100 fps.
pub const COAST_TICK: Duration = Duration::from_millis(10);

/// The instant to aim from: the clock (`now_ns`), except for a replayed frame that carries the
/// instant the robot's predictor took its list ([`frame_flags::REPLAYED`]).
pub fn aim_instant(list: &ArmorList, now_ns: u64) -> u64 {
    if list.frame_flags & frame_flags::REPLAYED != 0 && list.stamps.predictor_start_ns != 0 {
        list.stamps.predictor_start_ns
    } else {
        now_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replayed_list_is_aimed_from_the_recorded_instant_and_a_live_one_from_the_clock() {
        let mut list = ArmorList::default();
        list.stamps.predictor_start_ns = 5;
        assert_eq!(aim_instant(&list, 9), 9);
        list.frame_flags = frame_flags::REPLAYED | frame_flags::ATTITUDE_VALID;
        assert_eq!(aim_instant(&list, 9), 5);
        list.stamps.predictor_start_ns = 0;
        assert_eq!(aim_instant(&list, 9), 9);
    }
}
