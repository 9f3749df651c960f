//! Comparing a node's message with the recorded one: decoded, field by field, with the
//! fields that a faithful replay cannot reproduce left out (`outputs::record` module doc):
//! the planner's wall-clock solve times, and the plant's closing step count and times,
//! which depend on when `Stop` reached it.

use ascent_msgs::codec::decode;
use ascent_msgs::{
    Command, Estimate, ModelFactors, NodeStatus, PlannerStatus, PlantDone, Reference, Sensors,
    SessionControl, Truth,
};

/// The first field in which two messages differ, as each prints it.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldDifference {
    pub recorded: String,
    pub published: String,
}

/// `None` when `published` is the recorded message (byte for byte, or but for the fields
/// left out); else the first field that differs. A payload that does not decode is compared
/// as bytes.
pub fn first_difference(topic: &str, recorded: &[u8], published: &[u8]) -> Option<FieldDifference> {
    if recorded == published {
        return None;
    }
    let (Some(a), Some(b)) = (comparable(topic, recorded), comparable(topic, published)) else {
        return Some(FieldDifference {
            recorded: format!("{} bytes", recorded.len()),
            published: format!(
                "{} bytes that do not decode as the recorded type",
                published.len()
            ),
        });
    };
    if a == b {
        return None;
    }
    let (la, lb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    let i = (0..la.len().max(lb.len()))
        .find(|&i| la.get(i) != lb.get(i))
        .unwrap_or(0);
    let line = |l: &[&str]| {
        l.get(i)
            .map_or("(nothing)".to_string(), |s| s.trim().to_string())
    };
    Some(FieldDifference {
        recorded: line(&la),
        published: line(&lb),
    })
}

/// The message decoded by its topic's type, the fields left out zeroed, pretty-printed.
fn comparable(topic: &str, bytes: &[u8]) -> Option<String> {
    fn show<M: std::fmt::Debug>(m: M) -> String {
        format!("{m:#?}")
    }
    Some(match topic {
        "plant/sensors" => show(decode::<Sensors>(bytes).ok()?),
        "plant/truth" => show(decode::<Truth>(bytes).ok()?),
        "plant/done" => {
            let mut m = decode::<PlantDone>(bytes).ok()?;
            (m.steps, m.final_time_s, m.header.sim_time_s) = (0, 0.0, 0.0);
            show(m)
        }
        "estimator/estimate" => show(decode::<Estimate>(bytes).ok()?),
        "estimator/factors" => show(decode::<ModelFactors>(bytes).ok()?),
        "tracker/command" => show(decode::<Command>(bytes).ok()?),
        "planner/reference" => show(decode::<Reference>(bytes).ok()?),
        "planner/status" => {
            let mut m = decode::<PlannerStatus>(bytes).ok()?;
            m.solve_time_ms = 0.0;
            m.attempts.iter_mut().for_each(|a| a.solve_time_ms = 0.0);
            show(m)
        }
        "session/control" => show(decode::<SessionControl>(bytes).ok()?),
        t if t.starts_with("status/") => {
            let mut m = decode::<NodeStatus>(bytes).ok()?;
            if t == "status/plant" {
                m.header.sim_time_s = 0.0;
            }
            show(m)
        }
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ascent_msgs::codec::encode;
    use ascent_msgs::{Header, NodeState};

    fn status(dropped: u64, t: f64) -> Vec<u8> {
        let mut h = Header::new("plant", t);
        h.sequence = 2;
        encode(&NodeStatus {
            header: h,
            node: "plant".into(),
            state: NodeState::Finished,
            dropped_messages: dropped,
            last_error: String::new(),
        })
    }

    #[test]
    fn the_first_differing_field_is_named_and_left_out_fields_are_not() {
        assert_eq!(
            first_difference("status/plant", &status(0, 1.0), &status(0, 1.0)),
            None
        );
        // The plant's closing time depends on when Stop arrived.
        assert_eq!(
            first_difference("status/plant", &status(0, 1.0), &status(0, 2.0)),
            None
        );
        let d = first_difference("status/plant", &status(0, 1.0), &status(3, 1.0)).unwrap();
        assert_eq!(d.recorded, "dropped_messages: 0,");
        assert_eq!(d.published, "dropped_messages: 3,");
        let d = first_difference("status/plant", &status(0, 1.0), &[1, 2, 3]).unwrap();
        assert!(d.published.contains("do not decode"), "{d:?}");
    }
}
