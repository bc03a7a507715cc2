// The serial decoder as the sensor runs it on bytes from the MCU, and the properties it must
// keep on any input. Included (`include!`) by fuzz_targets/serial_frames.rs and by
// shared-types/tests/fuzz_corpus.rs, which replays the committed corpus and regressions on
// stable: one definition of what is fuzzed.

/// Runs `data` through the serial decoding: `data[0]` picks the read size the rest arrives in
/// (1–256 bytes: frames split across reads), each piece is pushed into a [`FrameParser`] and
/// drained as the sensor's `McuLink::poll` does, each GimbalState checked by
/// [`GimbalReading::from_packet`]; and the rest is decoded once by `decode_frame`. Panics
/// (the fuzzer's finding) when a property breaks: a frame that does not re-encode to itself,
/// a reading with a non-finite or non-unit value, a buffer over its cap, bytes unaccounted.
///
/// [`FrameParser`]: hawkeye_shared::protocol::FrameParser
/// [`GimbalReading::from_packet`]: hawkeye_shared::wire::GimbalReading::from_packet
pub fn check_serial_frames(data: &[u8]) {
    use hawkeye_shared::protocol::{decode_frame, Frame, FrameParser};
    use hawkeye_shared::wire::GimbalReading;

    let Some((&split, bytes)) = data.split_first() else {
        return;
    };
    let reencodes = |frame: &Frame| {
        if let Some(wire) = frame.encode() {
            let (again, len) = decode_frame(&wire).expect("a decoded frame re-encodes to a frame");
            assert_eq!(len, wire.len());
            assert!(again.bitwise_eq(frame), "{frame:?} re-decodes as {again:?}");
        }
    };
    if let Ok((frame, len)) = decode_frame(bytes) {
        assert_eq!(len, frame.frame_len());
        assert!(len <= bytes.len());
        reencodes(&frame);
    }
    let mut parser = FrameParser::new();
    let mut frame_bytes = 0u64;
    for piece in bytes.chunks(usize::from(split) + 1) {
        parser.push(piece);
        while let Some(frame) = parser.next_frame() {
            frame_bytes += frame.frame_len() as u64;
            reencodes(&frame);
            if let Frame::GimbalState { packet, .. } = frame {
                if let Ok(r) = GimbalReading::from_packet(&packet, 40.0) {
                    assert!((r.attitude.norm() - 1.0).abs() < 1e-9);
                    assert!(r.yaw_rate.is_finite() && r.pitch_rate.is_finite());
                    assert!(r.bullet_speed.is_finite() && r.bullet_speed <= 40.0);
                }
            }
        }
        assert!(parser.buffered() <= parser.capacity());
    }
    let s = *parser.stats();
    assert_eq!(s.bytes_received, bytes.len() as u64);
    assert_eq!(
        s.bytes_received,
        frame_bytes + s.bytes_discarded + parser.buffered() as u64,
        "bytes unaccounted: {s:?}"
    );
}
