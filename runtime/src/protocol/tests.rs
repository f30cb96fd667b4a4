use super::*;
use proptest::prelude::*;

fn samples() -> Vec<Message> {
    vec![
        Message::Hello {
            version: VERSION,
            client: "vo-ü".into(),
        },
        Message::Subscribe {
            cameras: vec![0, 3, 7],
        },
        Message::StatsRequest,
        Message::Bye,
        Message::Welcome {
            version: VERSION,
            server: "harrier 0.1".into(),
            cameras: vec![CameraInfo {
                id: 0,
                width: 640,
                height: 480,
                name: "synthetic".into(),
            }],
        },
        Message::Frame(FrameMsg {
            camera: 1,
            seq: 1 << 40,
            capture_ns: 123,
            clock: Clock::Monotonic,
            width: 640,
            height: 480,
            threshold: 5000,
            status: 1,
            outcome: WireOutcome::Corners,
            core: 4,
            detected: 9000,
            queued_us: 1,
            core_us: 2,
            total_us: 3,
            corners: vec![(1.5, 2.25, 9000.0), (100.0, 7.0, 1.0)],
            note: String::new(),
        }),
        Message::Stats(StatsMsg {
            submitted: 10,
            completed: 8,
            dropped_queue: 1,
            dropped_consumer: 0,
            errors: 1,
            client_dropped: 2,
            client_sent: 6,
            cores: vec![CoreStatsMsg {
                id: 2,
                frames: 4,
                failures: 1,
                retired: true,
            }],
        }),
        Message::Lagged {
            dropped: 3,
            total: 9,
        },
        Message::Error {
            code: code::MALFORMED,
            message: "bad".into(),
        },
        Message::Shutdown {
            reason: "SIGTERM".into(),
        },
        Message::Auth {
            token: "0123456789abcdef".into(),
        },
        Message::PatchRequest { size: 7 },
        Message::Patches(PatchesMsg {
            camera: 1,
            seq: 1 << 40,
            size: 3,
            pixels: (0..18).collect(),
        }),
        Message::RingRequest { camera: 3 },
        Message::Ring(RingMsg {
            camera: 3,
            slots: 8,
            slot_bytes: 4096 + 64,
            frame_bytes: 4096,
        }),
    ]
}

#[test]
fn a_ring_of_no_slots_or_too_many_is_refused() {
    for slots in [0u16, crate::ring::MAX_SLOTS + 1] {
        let b = encode(&Message::Ring(RingMsg {
            camera: 0,
            slots,
            slot_bytes: 128,
            frame_bytes: 64,
        }));
        assert_eq!(
            decode_framed(&b).unwrap_err(),
            ProtocolError::Range("ring slots"),
            "{slots} slots"
        );
    }
}

#[test]
fn patches_are_cut_around_the_nearest_pixel_with_the_edges_repeated() {
    // A 6x4 frame whose pixel (x, y) is 10y + x.
    let px: Vec<u8> = (0..4)
        .flat_map(|y| (0..6).map(move |x| 10 * y + x))
        .collect();
    let p = PatchesMsg::cut(
        2,
        9,
        3,
        (6, 4, &px),
        [(2.4, 1.6), (0.0, 0.0), (5.2, 3.49)].into_iter(),
    );
    assert_eq!((p.camera, p.seq, p.count()), (2, 9, 3));
    // (2.4, 1.6) is nearest pixel (2, 2).
    assert_eq!(p.patch(0).unwrap(), [11, 12, 13, 21, 22, 23, 31, 32, 33]);
    // At the corner of the frame the edge repeats.
    assert_eq!(p.patch(1).unwrap(), [0, 0, 1, 0, 0, 1, 10, 10, 11]);
    assert_eq!(p.patch(2).unwrap(), [24, 25, 25, 34, 35, 35, 34, 35, 35]);
    assert_eq!(p.patch(3), None);
    // As many as fit one message, never a larger one.
    let big = PatchesMsg::most(MAX_PATCH);
    let q = PatchesMsg::cut(
        0,
        0,
        MAX_PATCH,
        (6, 4, &px),
        std::iter::repeat_n((1.0, 1.0), big + 5),
    );
    assert_eq!(q.count(), big);
    assert!(encode_body(&Message::Patches(q)).len() <= MAX_MESSAGE);
}

#[test]
fn every_message_round_trips() {
    for m in samples() {
        let b = encode(&m);
        let (d, used) = decode_framed(&b).unwrap().unwrap();
        assert_eq!(used, b.len());
        assert_eq!(d, m);
        // Every strict prefix is incomplete, never an error or a wrong message.
        for cut in 0..b.len() {
            assert_eq!(decode_framed(&b[..cut]), Ok(None));
        }
        // Every truncated body is an error.
        let body = &b[4..];
        for cut in 1..body.len() {
            assert!(decode_body(&body[..cut]).is_err(), "{m:?} cut at {cut}");
        }
    }
}

#[test]
fn malformed_inputs_are_errors() {
    assert_eq!(check_length(0), Err(ProtocolError::Length(0)));
    assert!(check_length(MAX_MESSAGE as u32 + 1).is_err());
    assert_eq!(decode_body(&[0x7f]), Err(ProtocolError::UnknownType(0x7f)));
    assert_eq!(
        decode_body(&[kind::HELLO, b'X', b'R', b'R', b'R', 1, 0, 0, 0]),
        Err(ProtocolError::BadMagic)
    );
    assert!(matches!(
        decode_body(&[kind::BYE, 0]),
        Err(ProtocolError::Trailing { .. })
    ));
    // A frame claiming 2^32-1 corners does not allocate them.
    let mut b = encode_body(&samples()[5]);
    let n_at = 1 + 4 + 8 + 8 + 1 + 2 + 2 + 4 + 2 + 1 + 1 + 4 * 4;
    b[n_at..n_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(decode_body(&b).is_err());
    // A clock no version defines is refused, not guessed.
    let mut b = encode_body(&samples()[5]);
    let clock_at = 1 + 4 + 8 + 8;
    assert_eq!(b[clock_at], Clock::Monotonic as u8);
    b[clock_at] = 5;
    assert_eq!(decode_body(&b), Err(ProtocolError::Range("clock")));
}

fn text() -> impl Strategy<Value = String> {
    proptest::string::string_regex("(.|\\PC){0,40}").expect("regex")
}

/// Every message type, with any field values the protocol allows.
fn message() -> impl Strategy<Value = Message> {
    let camera =
        (any::<u32>(), any::<u32>(), any::<u32>(), text()).prop_map(|(id, width, height, name)| {
            CameraInfo {
                id,
                width,
                height,
                name,
            }
        });
    let frame = (
        (
            any::<u32>(),
            any::<u64>(),
            any::<u64>(),
            any::<u16>(),
            any::<u16>(),
        ),
        (
            any::<u32>(),
            any::<u16>(),
            0u8..3,
            any::<u8>(),
            any::<u32>(),
        ),
        (any::<u32>(), any::<u32>(), any::<u32>(), 0u8..5),
        proptest::collection::vec((any::<f32>(), any::<f32>(), any::<f32>()), 0..50),
        text(),
    )
        .prop_map(
            |(
                (camera, seq, capture_ns, width, height),
                (threshold, status, o, core, detected),
                (queued_us, core_us, total_us, clock),
                corners,
                note,
            )| {
                Message::Frame(FrameMsg {
                    camera,
                    seq,
                    capture_ns,
                    clock: Clock::from_wire(clock).expect("0..5 are clocks"),
                    width,
                    height,
                    threshold,
                    status,
                    outcome: [
                        WireOutcome::Corners,
                        WireOutcome::Dropped,
                        WireOutcome::Error,
                    ][o as usize],
                    core,
                    detected,
                    queued_us,
                    core_us,
                    total_us,
                    corners,
                    note,
                })
            },
        );
    let core = (any::<u16>(), any::<u64>(), any::<u32>(), any::<bool>()).prop_map(
        |(id, frames, failures, retired)| CoreStatsMsg {
            id,
            frames,
            failures,
            retired,
        },
    );
    let stats = (
        proptest::array::uniform7(any::<u64>()),
        proptest::collection::vec(core, 0..8),
    )
        .prop_map(|(v, cores)| {
            Message::Stats(StatsMsg {
                submitted: v[0],
                completed: v[1],
                dropped_queue: v[2],
                dropped_consumer: v[3],
                errors: v[4],
                client_dropped: v[5],
                client_sent: v[6],
                cores,
            })
        });
    prop_oneof![
        (any::<u16>(), text()).prop_map(|(version, client)| Message::Hello { version, client }),
        proptest::collection::vec(any::<u32>(), 0..40)
            .prop_map(|cameras| Message::Subscribe { cameras }),
        Just(Message::StatsRequest),
        Just(Message::Bye),
        text().prop_map(|token| Message::Auth { token }),
        (
            any::<u16>(),
            text(),
            proptest::collection::vec(camera, 0..5)
        )
            .prop_map(|(version, server, cameras)| Message::Welcome {
                version,
                server,
                cameras
            }),
        frame,
        stats,
        (any::<u64>(), any::<u64>())
            .prop_map(|(dropped, total)| Message::Lagged { dropped, total }),
        (any::<u16>(), text()).prop_map(|(code, message)| Message::Error { code, message }),
        text().prop_map(|reason| Message::Shutdown { reason }),
        any::<u8>().prop_map(|size| Message::PatchRequest { size }),
        any::<u32>().prop_map(|camera| Message::RingRequest { camera }),
        (
            any::<u32>(),
            1..=crate::ring::MAX_SLOTS,
            any::<u32>(),
            any::<u32>()
        )
            .prop_map(
                |(camera, slots, slot_bytes, frame_bytes)| Message::Ring(RingMsg {
                    camera,
                    slots,
                    slot_bytes,
                    frame_bytes
                })
            ),
        (any::<u32>(), any::<u64>(), 1u8..8, 0usize..6).prop_flat_map(|(camera, seq, size, n)| {
            proptest::collection::vec(any::<u8>(), n * size as usize * size as usize).prop_map(
                move |pixels| {
                    Message::Patches(PatchesMsg {
                        camera,
                        seq,
                        size,
                        pixels,
                    })
                },
            )
        }),
    ]
}

/// Compares as bytes: NaN scores are legal on the wire and NaN != NaN.
fn same(a: &Message, b: &Message) -> bool {
    encode(a) == encode(b)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]
    #[test]
    fn valid_messages_round_trip(m in message(), junk in proptest::collection::vec(any::<u8>(), 0..8)) {
        let b = encode(&m);
        let (d, used) = decode_framed(&b).unwrap().unwrap();
        prop_assert_eq!(used, b.len());
        prop_assert!(same(&d, &m), "{:?} became {:?}", m, d);
        if !matches!(m, Message::Frame(ref f) if f.corners.iter().any(|c| c.0.is_nan() || c.1.is_nan() || c.2.is_nan())) {
            prop_assert_eq!(&d, &m);
        }
        // Streamed in pieces with more bytes after it: the same message, the rest kept.
        let mut stream = b.clone();
        stream.extend_from_slice(&junk);
        let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
        let mut rd = MessageReader::default();
        let got = rt.block_on(rd.next(&mut &stream[..])).unwrap().unwrap();
        prop_assert!(same(&got, &m));
        prop_assert!(rd.buffered() <= junk.len());
        // Every strict prefix is incomplete, never an error.
        for cut in [0, 1, 3, 4, b.len() / 2, b.len() - 1] {
            prop_assert_eq!(decode_framed(&b[..cut.min(b.len() - 1)]), Ok(None));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = decode_framed(&bytes);
        if let Ok(m) = decode_body(&bytes) {
            // Whatever decodes re-encodes to the same bytes.
            prop_assert_eq!(encode_body(&m), bytes);
        }
    }

    #[test]
    fn mutated_messages_never_panic(i in 0usize..12, pos in any::<usize>(), val in any::<u8>()) {
        let mut b = encode(&samples()[i]);
        let p = pos % b.len();
        b[p] = val;
        let _ = decode_framed(&b);
    }
}
