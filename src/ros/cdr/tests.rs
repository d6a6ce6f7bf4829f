use super::*;
use crate::ros::msgs::*;

fn state() -> VehicleState {
    VehicleState {
        header: Header::intersection(Time {
            sec: 12,
            nanosec: 345,
        }),
        vehicle_id: "v7".into(),
        route: "DL".into(),
        x: 1.5,
        y: -2.25,
        speed: 8.0,
    }
}

fn round_trip<M: RosMessage + PartialEq>(m: &M) {
    let bytes = encode(m).unwrap();
    assert_eq!(&bytes[..4], &CDR_LE_HEADER);
    let back: M = decode(&bytes).unwrap();
    assert_eq!(&back, m);
}

#[test]
fn every_type_round_trips() {
    round_trip(&state());
    round_trip(&AccelerationCommand {
        header: Header::intersection(Time { sec: 1, nanosec: 2 }),
        vehicle_id: "v7".into(),
        acceleration: -3.5,
        state_stamp: Time {
            sec: 0,
            nanosec: 999_999_999,
        },
        cycle: u64::MAX,
        source: "policy".into(),
    });
    round_trip(&CoordinatorStatus {
        header: Header::intersection(Time { sec: 3, nanosec: 4 }),
        cycle: 17,
        vehicles: 4,
        controller: "vics".into(),
        fallback_reason: "two vehicles on slot DL".into(),
        policy_compute_s: 1e-3,
        vics_compute_s: 2e-2,
        cycle_latency_s: 4e-3,
        deadline_misses: 1,
        rejected_inputs: 9,
        clamped_commands: 2,
        supervised_vehicles: 4,
        supervisor_replaced: 2,
        supervisor_unsafe: 1,
        supervisor_compute_s: 2.5e-5,
        supervisor_replaced_ids: "v1,v7".into(),
    });
    round_trip(&EpisodeEvent {
        header: Header::intersection(Time { sec: 5, nanosec: 6 }),
        episode_index: 2,
        seed: 1234,
        outcome: "success".into(),
        length_steps: 180,
        reward: -12.5,
        deadline_misses: 0,
    });
    round_trip(&RejectedInput {
        header: Header::intersection(Time { sec: 7, nanosec: 8 }),
        vehicle_id: "v3".into(),
        topic: "/crossway/vehicle/v3/state".into(),
        reason: "off_route".into(),
    });
}

#[test]
fn nan_survives_round_trip() {
    let s = CoordinatorStatus {
        policy_compute_s: f64::NAN,
        ..Default::default()
    };
    let back: CoordinatorStatus = decode(&encode(&s).unwrap()).unwrap();
    assert!(back.policy_compute_s.is_nan());
}

#[test]
fn vehicle_state_bytes_match_the_cdr_layout() {
    let s = VehicleState {
        header: Header {
            stamp: Time { sec: 1, nanosec: 2 },
            frame_id: "f".into(),
        },
        vehicle_id: "a".into(),
        route: "DL".into(),
        x: 1.0,
        y: 2.0,
        speed: 3.0,
    };
    let mut expected: Vec<u8> = vec![0, 1, 0, 0];
    expected.extend(1i32.to_le_bytes());
    expected.extend(2u32.to_le_bytes());
    expected.extend(2u32.to_le_bytes()); // "f\0"
    expected.extend(b"f\0\0\0"); // + padding to 4
    expected.extend(2u32.to_le_bytes()); // "a\0"
    expected.extend(b"a\0\0\0");
    expected.extend(3u32.to_le_bytes()); // "DL\0"
    expected.extend(b"DL\0");
    // Offsets are relative to the payload start (after the 4-byte header): 31 -> pad to 32.
    expected.extend([0u8]);
    expected.extend(1f64.to_le_bytes());
    expected.extend(2f64.to_le_bytes());
    expected.extend(3f64.to_le_bytes());
    assert_eq!(encode(&s).unwrap(), expected);
}

#[test]
fn big_endian_input_decodes() {
    let s = state();
    let mut be = vec![0u8, 0, 0, 0];
    be.extend(cdr_encoding::to_vec::<_, byteorder::BigEndian>(&s).unwrap());
    let back: VehicleState = decode(&be).unwrap();
    assert_eq!(back, s);
}

#[test]
fn malformed_cdr_is_an_error_not_a_panic() {
    let good = encode(&state()).unwrap();
    // Too short, wrong representation id, every truncation, trailing garbage.
    assert!(matches!(
        decode::<VehicleState>(&[0, 1]),
        Err(CdrError::TooShort(2))
    ));
    let mut bad_id = good.clone();
    bad_id[1] = 0x03; // PL_CDR_LE
    assert!(matches!(
        decode::<VehicleState>(&bad_id),
        Err(CdrError::UnsupportedRepresentation(_))
    ));
    for cut in 4..good.len() {
        assert!(
            decode::<VehicleState>(&good[..cut]).is_err(),
            "truncated at {cut} decoded"
        );
    }
    let mut long = good.clone();
    long.extend([0u8; 8]);
    assert!(matches!(
        decode::<VehicleState>(&long),
        Err(CdrError::TrailingBytes(8))
    ));
    // Absurd string length, invalid UTF-8, random bytes of every length.
    let mut huge = good.clone();
    huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(decode::<VehicleState>(&huge).is_err());
    let mut utf = good.clone();
    utf[16] = 0xff;
    assert!(decode::<VehicleState>(&utf).is_err());
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    for len in 0..200 {
        let mut buf = vec![0u8, 1, 0, 0];
        for _ in 0..len {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            buf.push(x as u8);
        }
        let _ = decode::<VehicleState>(&buf);
        let _ = decode::<AccelerationCommand>(&buf);
        let _ = decode::<CoordinatorStatus>(&buf);
        let _ = decode::<EpisodeEvent>(&buf);
    }
}
