//! Golden vectors: `golden/<Type>.hex` holds the encoding of the instance in
//! `common/mod.rs`. Checked both ways; regenerate with
//! `ASCENT_BLESS=1 cargo test -p ascent-msgs --test golden` (after a deliberate
//! wire change, which also needs a new `SCHEMA_VERSION`).

mod common;

use std::path::PathBuf;

use ascent_msgs::codec::{decode, encode};
use ascent_msgs::Message;

/// Bytes per line of a `.hex` file.
const LINE_BYTES: usize = 32;

fn golden_path(type_name: &str) -> PathBuf {
    let short = type_name.strip_prefix("ascent.").unwrap_or(type_name);
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("golden")
        .join(format!("{short}.hex"))
}

fn to_hex_lines(bytes: &[u8]) -> String {
    bytes
        .chunks(LINE_BYTES)
        .map(|line| hex::encode(line) + "\n")
        .collect()
}

fn check_golden<M: Message>(instance: M) {
    instance.validate().expect("the golden instance is valid");
    let path = golden_path(M::TYPE_NAME);
    let encoded = encode(&instance);
    if std::env::var_os("ASCENT_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, to_hex_lines(&encoded)).expect("write golden file");
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; create it with ASCENT_BLESS=1 cargo test -p ascent-msgs --test golden",
            path.display()
        )
    });
    let digits: String = text.chars().filter(|c| !c.is_whitespace()).collect();
    let golden = hex::decode(&digits).expect("golden file is hex");
    assert_eq!(
        hex::encode(&encoded),
        hex::encode(&golden),
        "{}: encode(instance) differs from {}",
        M::TYPE_NAME,
        path.display()
    );
    let decoded: M = decode(&golden).expect("golden bytes decode");
    assert_eq!(decoded, instance, "{}: decode(file) differs", M::TYPE_NAME);
}

macro_rules! golden_tests {
    ($($name:ident => $instance:expr),+ $(,)?) => {
        $(
            #[test]
            fn $name() {
                check_golden($instance);
            }
        )+
    };
}

golden_tests! {
    sensors_matches_golden_vector => common::sensors(),
    truth_matches_golden_vector => common::truth(),
    estimate_matches_golden_vector => common::estimate(),
    model_factors_matches_golden_vector => common::model_factors(),
    command_matches_golden_vector => common::command(),
    reference_matches_golden_vector => common::reference(),
    planner_status_matches_golden_vector => common::planner_status(),
    session_control_matches_golden_vector => common::session_control(),
    node_status_matches_golden_vector => common::node_status(),
    plant_done_matches_golden_vector => common::plant_done(),
    campaign_case_matches_golden_vector => common::campaign_case(),
    case_ack_matches_golden_vector => common::case_ack(),
    case_result_matches_golden_vector => common::case_result(),
}

#[test]
fn header_is_the_first_bytes_of_every_message() {
    // schema_version u16, sequence u64, sim_time_s f64, sender (u64 length + UTF-8).
    let m = common::command();
    let bytes = encode(&m);
    assert_eq!(&bytes[0..2], &3u16.to_le_bytes());
    assert_eq!(&bytes[2..10], &43u64.to_le_bytes());
    assert_eq!(&bytes[10..18], &0.42f64.to_le_bytes());
    assert_eq!(&bytes[18..26], &7u64.to_le_bytes());
    assert_eq!(&bytes[26..33], b"tracker");
}
