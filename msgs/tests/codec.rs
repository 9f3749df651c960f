//! The decoder refuses every malformed input with a typed error and never
//! panics.

mod common;

use ascent_msgs::codec::{decode, encode, MAX_MESSAGE_BYTES};
use ascent_msgs::*;
use common::XorShift;

/// Runs `f` once per message type with that type's golden instance.
macro_rules! for_each_message {
    ($f:ident) => {
        $f(common::sensors());
        $f(common::truth());
        $f(common::estimate());
        $f(common::model_factors());
        $f(common::command());
        $f(common::reference());
        $f(common::planner_status());
        $f(common::session_control());
        $f(common::node_status());
        $f(common::plant_done());
        $f(common::campaign_case());
        $f(common::case_ack());
        $f(common::case_result());
    };
}

#[test]
fn every_message_round_trips() {
    fn check<M: Message>(m: M) {
        assert_eq!(decode::<M>(&encode(&m)), Ok(m));
    }
    for_each_message!(check);
}

#[test]
fn wrong_schema_version_is_refused_as_wrong_version() {
    fn check<M: Message>(mut m: M) {
        m.header_mut().schema_version = SCHEMA_VERSION + 1;
        let expected = Err(MsgError::WrongVersion {
            type_name: M::TYPE_NAME,
            found: SCHEMA_VERSION + 1,
            expected: SCHEMA_VERSION,
        });
        assert_eq!(m.validate(), expected.clone().map(|_: M| ()));
        assert_eq!(decode::<M>(&encode(&m)), expected);
        // Only the version bytes are looked at: a next-version layout of any length is
        // refused as such.
        assert_eq!(
            decode::<M>(&(SCHEMA_VERSION + 1).to_le_bytes()),
            Err(MsgError::WrongVersion {
                type_name: M::TYPE_NAME,
                found: SCHEMA_VERSION + 1,
                expected: SCHEMA_VERSION,
            })
        );
    }
    for_each_message!(check);
}

#[test]
fn every_truncation_is_refused_as_truncated() {
    fn check<M: Message>(m: M) {
        let bytes = encode(&m);
        for len in 0..bytes.len() {
            match decode::<M>(&bytes[..len]) {
                Err(MsgError::Truncated {
                    type_name,
                    length,
                    additional,
                }) => {
                    assert_eq!(type_name, M::TYPE_NAME);
                    assert_eq!(length, len);
                    assert!(additional > 0);
                }
                other => panic!("{} cut to {len} bytes: {other:?}", M::TYPE_NAME),
            }
        }
    }
    for_each_message!(check);
}

#[test]
fn trailing_bytes_are_refused() {
    fn check<M: Message>(m: M) {
        let mut bytes = encode(&m);
        let used = bytes.len();
        for extra in 1..=9 {
            bytes.push(0);
            assert_eq!(
                decode::<M>(&bytes),
                Err(MsgError::TrailingBytes {
                    type_name: M::TYPE_NAME,
                    used,
                    trailing: extra
                })
            );
        }
    }
    for_each_message!(check);
}

#[test]
fn nan_is_refused_by_decode_naming_the_field() {
    let mut m = common::sensors();
    m.overload_y = f64::NAN;
    match decode::<Sensors>(&encode(&m)) {
        Err(MsgError::NonFinite {
            type_name: "ascent.Sensors",
            field,
            value,
        }) => {
            assert_eq!(field, "overload_y");
            assert!(value.is_nan());
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_enum_tag_bool_and_utf8_are_undecodable() {
    // Command ends with the u32 status tag: 6 is past the last variant (5 StaleEstimate).
    let mut bytes = encode(&common::command());
    let n = bytes.len();
    bytes[n - 4..].copy_from_slice(&6u32.to_le_bytes());
    assert!(matches!(
        decode::<Command>(&bytes),
        Err(MsgError::Undecodable { .. })
    ));

    // ModelFactors ends with the bool `converged`: only 0 and 1 are bools.
    let mut bytes = encode(&common::model_factors());
    *bytes.last_mut().unwrap() = 2;
    assert!(matches!(
        decode::<ModelFactors>(&bytes),
        Err(MsgError::Undecodable { .. })
    ));

    // Header sender "tracker" starts at offset 26: make it invalid UTF-8.
    let mut bytes = encode(&common::command());
    bytes[26] = 0xff;
    assert!(matches!(
        decode::<Command>(&bytes),
        Err(MsgError::Undecodable { .. })
    ));
}

#[test]
fn huge_length_prefix_is_refused_without_allocating_it() {
    // Sender length 2^62 and 17 MiB: over the limit, refused before any allocation.
    for len in [1u64 << 62, (MAX_MESSAGE_BYTES as u64) + 1] {
        let mut bytes = encode(&common::command());
        bytes[18..26].copy_from_slice(&len.to_le_bytes());
        assert!(
            matches!(decode::<Command>(&bytes), Err(MsgError::Undecodable { .. })),
            "{len}"
        );
    }
    // Reference t_s length 2^61 (times 8 bytes overflows the limit).
    let r = common::reference();
    let mut bytes = encode(&r);
    // Find the t_s length prefix: it follows mesh_degrees (u64 len + 2 × u32).
    let header_len = 2 + 8 + 8 + 8 + r.header.sender.len();
    let t_s_at = header_len + 8 + 6 * 8 + (8 + 2 * 8) + (8 + 2 * 4);
    assert_eq!(&bytes[t_s_at..t_s_at + 8], &4u64.to_le_bytes());
    bytes[t_s_at..t_s_at + 8].copy_from_slice(&(1u64 << 61).to_le_bytes());
    assert!(matches!(
        decode::<Reference>(&bytes),
        Err(MsgError::Undecodable { .. })
    ));
    // An over-limit input is refused by its size.
    let big = vec![1u8; MAX_MESSAGE_BYTES + 1];
    assert!(matches!(
        decode::<Reference>(&big),
        Err(MsgError::Undecodable { .. })
    ));
}

/// Whatever decodes is a validated message that re-encodes to the same bytes;
/// everything else is a typed error. Thousands of random and mutated inputs.
#[test]
fn random_and_mutated_bytes_never_panic() {
    fn check<M: Message>(m: M) {
        let golden = encode(&m);
        let mut rng = XorShift(0x9e37_79b9_7f4a_7c15 ^ golden.len() as u64);
        let mut accepted = 0;
        for round in 0..4000 {
            let bytes: Vec<u8> = match round % 4 {
                // Pure noise, behind a valid version so the decoder goes further.
                0 => {
                    let len = rng.below(2 * golden.len() + 8);
                    let mut b: Vec<u8> = (0..len).map(|_| rng.byte()).collect();
                    if b.len() >= 2 {
                        b[..2].copy_from_slice(&SCHEMA_VERSION.to_le_bytes());
                    }
                    b
                }
                // A few random bytes of a valid message overwritten.
                1 => {
                    let mut b = golden.clone();
                    for _ in 0..1 + rng.below(4) {
                        let i = rng.below(b.len());
                        b[i] = rng.byte();
                    }
                    b
                }
                // One bit flipped.
                2 => {
                    let mut b = golden.clone();
                    let i = rng.below(b.len());
                    b[i] ^= 1 << rng.below(8);
                    b
                }
                // Cut and spliced with noise.
                _ => {
                    let mut b = golden[..rng.below(golden.len())].to_vec();
                    b.extend((0..rng.below(16)).map(|_| rng.byte()));
                    b
                }
            };
            if let Ok(decoded) = decode::<M>(&bytes) {
                accepted += 1;
                assert_eq!(decoded.validate(), Ok(()));
                assert_eq!(encode(&decoded), bytes, "{}: not canonical", M::TYPE_NAME);
            }
        }
        // Flipping bits in float payloads mostly gives valid messages: the
        // generator does reach the success path.
        assert!(accepted > 0, "{}", M::TYPE_NAME);
    }
    for_each_message!(check);
}
