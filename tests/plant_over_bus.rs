//! The plant as its own process, driven in lockstep over a real Zenoh router on loopback:
//! every sensor frame it sends equals, bit for bit, an in-process run of the plant library
//! under the same commands — and a corrupt command on its key is counted and dropped.

mod common;

use ascent_model::{Bias, Vehicle};
use ascent_msgs::keys::Topic;
use ascent_msgs::{
    Command, Header, NodeState, NodeStatus, PlantDone, Sensors, SessionAction, SessionControl,
    TrackerStatus,
};
use ascent_plant::{Plant, PlantConfig, SensorNoise};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// The commands the test driver answers each frame with: a feedback law on the measured
/// altitude and velocity, so the two runs agree only if every frame is bit-identical.
fn law(s: &Sensors) -> (f64, f64) {
    if s.header.sim_time_s < 3.0 {
        return (2.0, 8f64.to_radians());
    }
    let throttle = (1.2 - 1e-3 * (s.velocity_mps - 300.0)).clamp(0.2, 2.0);
    let alpha_deg = (4.0 - 2e-4 * (s.altitude_m - 1500.0)).clamp(-1.0, 6.0);
    (throttle, alpha_deg.to_radians())
}

fn frame_bits(s: &Sensors) -> [u64; 8] {
    [
        s.step,
        s.header.sim_time_s.to_bits(),
        s.altitude_m.to_bits(),
        s.velocity_mps.to_bits(),
        s.mass_kg.to_bits(),
        s.range_m.to_bits(),
        s.overload_x.to_bits(),
        s.overload_y.to_bits(),
    ]
}

#[test]
fn plant_process_in_lockstep_matches_the_library_bit_for_bit() {
    let dir = common::scratch_dir("plant_over_bus");
    let cfg = PlantConfig {
        duration_s: 12.0, // 1200 steps of 10 ms
        bias: Bias::TABLE3,
        noise: SensorNoise {
            altitude_m: 1.0,
            velocity_mps: 0.1,
            overload_g: 1e-3,
            ..Default::default()
        },
        seed: 42,
        initial_throttle: 2.0,
        initial_alpha_deg: 8.0,
        ..Default::default()
    };
    let cfg_path = dir.join("plant.toml");
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();

    let (_router, endpoint) = common::start_router();
    let session = "plant-lockstep";
    let bus = common::client(session, &endpoint);
    let sensors = bus.subscriber::<Sensors>(Topic::PlantSensors).unwrap();
    let done = bus.subscriber::<PlantDone>(Topic::PlantDone).unwrap();
    let statuses = bus.node_status_subscriber().unwrap();
    let mut commands = bus.publisher::<Command>(Topic::TrackerCommand).unwrap();
    let mut control = bus
        .publisher::<SessionControl>(Topic::SessionControl)
        .unwrap();
    let command_key = Topic::TrackerCommand.key_expr(bus.session_name());
    let watch = bus.watch_alive().unwrap();

    let _plant = common::spawn_node(
        &[
            "plant",
            "--session",
            session,
            "--connect",
            &endpoint,
            "--config",
            cfg_path.to_str().unwrap(),
        ],
        &dir.join("plant.log"),
    );
    common::wait_alive(&watch, "plant");
    control
        .put(SessionControl {
            header: Header::new("launcher", 0.0),
            action: SessionAction::Start,
        })
        .unwrap();

    let mut received = Vec::new();
    let mut last_frame = Instant::now();
    let end = loop {
        if let Some(d) = done.try_recv().unwrap() {
            break d;
        }
        let Some(s) = sensors.recv_timeout(Duration::from_millis(50)).unwrap() else {
            assert!(
                last_frame.elapsed() < Duration::from_secs(10),
                "no sensor frame within 10 s after step {}",
                received.len()
            );
            continue;
        };
        last_frame = Instant::now();
        let (throttle, alpha_rad) = law(&s);
        if s.step == 500 {
            // A corrupt sample and a stale command on the command key: dropped / ignored.
            bus.zenoh()
                .put(&command_key, vec![0xde, 0xad, 0xbe, 0xef])
                .wait()
                .unwrap();
            let stale = Command {
                header: Header::new("tracker", 0.0),
                step: 3,
                throttle: 0.0,
                alpha_rad: 0.0,
                status: TrackerStatus::Tracking,
            };
            commands.put(stale).unwrap();
        }
        commands
            .put(Command {
                header: Header::new("tracker", s.header.sim_time_s),
                step: s.step,
                throttle,
                alpha_rad,
                status: TrackerStatus::Tracking,
            })
            .unwrap();
        received.push(s);
    };
    // The final NodeStatus carries the plant's count of dropped samples.
    let status: NodeStatus = loop {
        let st = statuses
            .recv_timeout(Duration::from_secs(5))
            .unwrap()
            .expect("a final NodeStatus");
        if st.state == NodeState::Finished {
            break st;
        }
    };
    control
        .put(SessionControl {
            header: Header::new("launcher", end.final_time_s),
            action: SessionAction::Stop {
                reason: "done".into(),
            },
        })
        .unwrap();
    // The last frame (step 1200) may still be in flight when PlantDone is read.
    while received.len() < 1201 {
        match sensors.recv_timeout(Duration::from_secs(2)).unwrap() {
            Some(s) => received.push(s),
            None => break,
        }
    }

    assert_eq!(end.steps, 1200, "{end:?}");
    assert_eq!(received.len(), 1201, "frames 0..=1200");
    assert_eq!(
        status.dropped_messages, 1,
        "the corrupt sample is counted: {status:?}"
    );

    // The same flight in this process.
    let mut plant = Plant::new(Arc::new(Vehicle::default_vehicle()), cfg).unwrap();
    for (k, over_bus) in received.iter().enumerate() {
        let local = ascent_plant::wire::sensors_msg(&plant.sensors());
        assert_eq!(over_bus.step, k as u64);
        assert_eq!(
            frame_bits(over_bus),
            frame_bits(&local),
            "frame {k} differs:\n bus   {over_bus:?}\n local {local:?}"
        );
        if k < 1200 {
            let (throttle, alpha) = law(&local);
            plant.apply(throttle, alpha);
            plant.advance().unwrap();
        }
    }
    assert_eq!(
        over_bus_seqs(&received),
        (1..=1201).collect::<Vec<u64>>(),
        "sequence numbers without gaps"
    );
}

fn over_bus_seqs(frames: &[Sensors]) -> Vec<u64> {
    frames.iter().map(|s| s.header.sequence).collect()
}
