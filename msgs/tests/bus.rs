//! The typed helpers over real Zenoh sessions: in one session, and between
//! sessions through a router on a loopback port.

mod common;

use std::time::{Duration, Instant};

use ascent_msgs::bus::{AliveEvent, Mode};
use ascent_msgs::codec::{encode, encoding_string};
use ascent_msgs::*;
use zenoh::bytes::Encoding;
use zenoh::Wait;

const WAIT: Duration = Duration::from_secs(5);

fn session(name: &str) -> SessionName {
    SessionName::new(name).unwrap()
}

fn node(name: &str) -> NodeName {
    NodeName::new(name).unwrap()
}

/// A standalone peer: no endpoints, no scouting; talks to itself only.
fn lone_bus(name: &str) -> Bus {
    Bus::connect(BusConfig::new(session(name))).expect("open a lone peer")
}

fn free_loopback_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Polls `recv` until a message arrives or [`WAIT`] passes.
/// A router of session `name` listening on a free loopback port, and its endpoint.
fn loopback_router(name: &str) -> (Bus, String) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port());
    let router = Bus::connect(
        BusConfig::new(session(name))
            .mode(Mode::Router)
            .listen(endpoint.clone()),
    )
    .unwrap();
    (router, endpoint)
}

fn first<M: Message>(sub: &TypedSubscriber<M>) -> M {
    sub.recv_timeout(WAIT)
        .expect("subscription open")
        .unwrap_or_else(|| panic!("no {} within {WAIT:?}", M::TYPE_NAME))
}

#[test]
fn publisher_numbers_messages_and_subscriber_receives_them_in_order() {
    let bus = lone_bus("order");
    let sub = bus.subscriber::<Command>(Topic::TrackerCommand).unwrap();
    let mut publisher = bus.publisher::<Command>(Topic::TrackerCommand).unwrap();
    assert_eq!(publisher.key_expr(), "ascent/order/tracker/command");
    for step in 0..5u64 {
        let mut m = common::command();
        m.header.sequence = 999; // overwritten by the publisher
        m.step = step;
        assert_eq!(publisher.put(&mut m).unwrap(), step + 1);
        assert_eq!(m.header.sequence, step + 1);
    }
    for step in 0..5u64 {
        let got = first(&sub);
        assert_eq!((got.step, got.header.sequence), (step, step + 1));
    }
    assert_eq!(sub.try_recv().unwrap(), None);
    assert_eq!(sub.dropped(), 0);
    bus.close().unwrap();
}

#[test]
fn bad_samples_are_counted_and_dropped_and_good_ones_still_arrive() {
    let bus = lone_bus("bad");
    let sub = bus.subscriber::<Sensors>(Topic::PlantSensors).unwrap();
    let key = Topic::PlantSensors.key_expr(bus.session_name());
    let put = |bytes: Vec<u8>, encoding: &str| {
        bus.zenoh()
            .put(key.clone(), bytes)
            .encoding(Encoding::from(encoding))
            .wait()
            .unwrap()
    };
    let right = encoding_string::<Sensors>();
    assert_eq!(right, "application/octet-stream;ascent.Sensors/3");

    put(b"garbage".to_vec(), &right); // undecodable
    let mut nan = common::sensors();
    nan.velocity_mps = f64::NAN;
    put(encode(&nan), &right); // invalid content
    let mut v2 = common::sensors();
    v2.header.schema_version = ascent_msgs::SCHEMA_VERSION + 1;
    let mut forged = common::sensors();
    forged.header.sender = "intruder".into();
    put(encode(&v2), &right); // wrong version
    put(
        encode(&common::sensors()),
        "application/octet-stream;ascent.Truth/1",
    ); // wrong type
    put(encode(&common::sensors()), "text/plain"); // no schema
    bus.zenoh().delete(key.clone()).wait().unwrap(); // delete sample
                                                     // A raw put with the documented encoding string is accepted, as a
                                                     // foreign-language node would send it.
    put(encode(&common::sensors()), &right);

    assert_eq!(first(&sub), common::sensors());
    assert_eq!(sub.dropped(), 6);
    assert!(matches!(
        sub.last_error(),
        Some(MsgError::Undecodable { .. })
    ));
    assert_eq!(sub.try_recv().unwrap(), None);
}

#[test]
fn subscriber_reports_each_kind_of_bad_sample() {
    let bus = lone_bus("kinds");
    let sub = bus.subscriber::<Sensors>(Topic::PlantSensors).unwrap();
    let key = Topic::PlantSensors.key_expr(bus.session_name());
    let right = encoding_string::<Sensors>();
    let mut nan = common::sensors();
    nan.velocity_mps = f64::NAN;
    let mut v2 = common::sensors();
    v2.header.schema_version = ascent_msgs::SCHEMA_VERSION + 1;
    let mut forged = common::sensors();
    forged.header.sender = "intruder".into();
    type Case<'a> = (Vec<u8>, &'a str, fn(&MsgError) -> bool);
    let cases: Vec<Case> = vec![
        (vec![ascent_msgs::SCHEMA_VERSION as u8, 0, 3], &right, |e| {
            matches!(e, MsgError::Truncated { .. })
        }),
        (
            encode(&nan),
            &right,
            |e| matches!(e, MsgError::NonFinite { field, .. } if field == "velocity_mps"),
        ),
        (
            encode(&v2),
            &right,
            |e| matches!(e, MsgError::WrongVersion { found, .. } if *found == ascent_msgs::SCHEMA_VERSION + 1),
        ),
        (encode(&common::sensors()), "text/plain", |e| {
            matches!(e, MsgError::WrongEncoding { .. })
        }),
        // Well-formed, but not from the key's one publisher (the plant).
        (encode(&forged), &right, |e| {
            matches!(e, MsgError::WrongSender { found, expected, .. }
                if found == "intruder" && expected == "plant")
        }),
    ];
    for (i, (bytes, encoding, is_expected)) in cases.into_iter().enumerate() {
        bus.zenoh()
            .put(key.clone(), bytes)
            .encoding(Encoding::from(encoding))
            .wait()
            .unwrap();
        let deadline = Instant::now() + WAIT;
        while sub.dropped() < i as u64 + 1 && Instant::now() < deadline {
            assert_eq!(sub.recv_timeout(Duration::from_millis(10)).unwrap(), None);
        }
        let error = sub.last_error().expect("a dropped sample");
        assert!(is_expected(&error), "case {i}: {error:?}");
    }
    // The key's own publisher still gets through.
    bus.zenoh()
        .put(key, encode(&common::sensors()))
        .encoding(Encoding::from(right.as_str()))
        .wait()
        .unwrap();
    assert_eq!(first(&sub), common::sensors());
}

#[test]
fn publisher_refuses_an_invalid_message_without_using_a_sequence_number() {
    let bus = lone_bus("refuse");
    let mut publisher = bus.publisher::<Reference>(Topic::PlannerReference).unwrap();
    let mut bad = common::reference();
    bad.t_s.swap(0, 1);
    match publisher.put(bad) {
        Err(BusError::Invalid {
            key_expr,
            source: MsgError::Invalid { field, .. },
        }) => {
            assert_eq!(key_expr, "ascent/refuse/planner/reference");
            assert_eq!(field, "t_s[1]");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(publisher.next_sequence(), 1);
    assert_eq!(publisher.put(common::reference()).unwrap(), 1);
}

#[test]
fn a_topic_only_carries_its_own_message_type() {
    let bus = lone_bus("mismatch");
    match bus.publisher::<Truth>(Topic::PlantSensors) {
        Err(BusError::TopicMismatch {
            key_expr,
            expected,
            requested,
        }) => {
            assert_eq!(key_expr, "ascent/mismatch/plant/sensors");
            assert_eq!((expected, requested), ("ascent.Sensors", "ascent.Truth"));
        }
        other => panic!("{other:?}"),
    }
    assert!(bus
        .subscriber::<Command>(Topic::NodeStatus(node("x")))
        .is_err());
}

#[test]
fn node_status_subscriber_hears_every_node() {
    let bus = lone_bus("statuses");
    let sub = bus.node_status_subscriber().unwrap();
    for name in ["plant", "tracker"] {
        let mut publisher = bus
            .publisher::<NodeStatus>(Topic::NodeStatus(node(name)))
            .unwrap();
        let mut m = common::node_status();
        m.node = name.into();
        m.header.sender = name.into();
        publisher.put(m).unwrap();
    }
    assert_eq!(first(&sub).node, "plant");
    assert_eq!(first(&sub).node, "tracker");
}

#[test]
fn waiting_for_liveliness_names_the_missing_nodes() {
    let bus = lone_bus("alive");
    let _plant = bus.declare_alive(&node("plant")).unwrap();
    match bus.wait_for_alive(
        &[node("plant"), node("tracker"), node("planner")],
        Duration::from_millis(300),
    ) {
        Err(BusError::NodesMissing {
            session, missing, ..
        }) => {
            assert_eq!(session, "alive");
            assert_eq!(missing, ["planner", "tracker"]);
        }
        other => panic!("{other:?}"),
    }
    let _tracker = bus.declare_alive(&node("tracker")).unwrap();
    let _planner = bus.declare_alive(&node("planner")).unwrap();
    bus.wait_for_alive(&[node("plant"), node("tracker"), node("planner")], WAIT)
        .unwrap();
}

#[test]
fn two_clients_talk_through_a_router_and_see_each_other_come_and_go() {
    let (router, endpoint) = loopback_router("routed");
    let client = |_: &str| {
        Bus::connect(
            BusConfig::new(session("routed"))
                .mode(Mode::Client)
                .connect(&endpoint),
        )
        .unwrap()
    };
    let (plant, tracker) = (client("plant"), client("tracker"));

    let watch = router.watch_alive().unwrap();
    let token = tracker.declare_alive(&node("tracker")).unwrap();
    plant.wait_for_alive(&[node("tracker")], WAIT).unwrap();
    assert_eq!(
        watch.recv_timeout(WAIT).unwrap(),
        Some(AliveEvent::Alive(node("tracker")))
    );

    let commands = plant.subscriber::<Command>(Topic::TrackerCommand).unwrap();
    let mut publisher = tracker.publisher::<Command>(Topic::TrackerCommand).unwrap();
    // Subscriptions propagate asynchronously: publish until the first arrives.
    let deadline = Instant::now() + WAIT;
    let got = loop {
        publisher.put(common::command()).unwrap();
        if let Some(m) = commands.recv_timeout(Duration::from_millis(50)).unwrap() {
            break m;
        }
        assert!(Instant::now() < deadline, "no command through the router");
    };
    assert_eq!(got.step, common::command().step);

    drop(token);
    assert_eq!(
        watch.recv_timeout(WAIT).unwrap(),
        Some(AliveEvent::Gone(node("tracker")))
    );
    // Another session's traffic on the same router is not seen.
    let other = Bus::connect(
        BusConfig::new(session("other"))
            .mode(Mode::Client)
            .connect(&endpoint),
    )
    .unwrap();
    let _x = other.declare_alive(&node("tracker")).unwrap();
    assert_eq!(
        watch.recv_timeout(Duration::from_millis(300)).unwrap(),
        None
    );
}

#[test]
fn router_with_credentials_admits_only_the_right_password() {
    let dir = std::env::temp_dir().join(format!("ascent-msgs-auth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let dictionary = dir.join("users.txt");
    std::fs::write(&dictionary, "node:s3cret\n").unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port());
    let _router = Bus::connect(
        BusConfig::new(session("auth"))
            .mode(Mode::Router)
            .listen(&endpoint)
            .accept_credentials_file(&dictionary),
    )
    .unwrap();
    let client = |password: &str| {
        Bus::connect(
            BusConfig::new(session("auth"))
                .mode(Mode::Client)
                .connect(&endpoint)
                .credentials("node", password),
        )
    };
    assert!(client("s3cret").is_ok());
    assert!(matches!(client("wrong"), Err(BusError::Zenoh { .. })));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn config_errors_name_the_setting() {
    let bad_endpoint = BusConfig::new(session("cfg")).connect("not an endpoint");
    assert!(matches!(
        bad_endpoint.validate(),
        Err(BusError::Config {
            field: "connect",
            ..
        })
    ));
    let lost_client = BusConfig::new(session("cfg")).mode(Mode::Client);
    assert!(matches!(
        lost_client.validate(),
        Err(BusError::Config {
            field: "connect",
            ..
        })
    ));
    let empty_password = BusConfig::new(session("cfg")).credentials("u", "");
    assert!(matches!(
        empty_password.validate(),
        Err(BusError::Config {
            field: "credentials",
            ..
        })
    ));
    let bad_override = BusConfig::new(session("cfg")).zenoh_override("no/such/key", "1");
    assert!(matches!(
        bad_override.to_zenoh_config(),
        Err(BusError::Config {
            field: "zenoh_overrides",
            ..
        })
    ));
    // The default listens nowhere and does not scout.
    let config = BusConfig::new(session("cfg")).to_zenoh_config().unwrap();
    assert_eq!(
        config
            .get_json("listen/endpoints")
            .unwrap()
            .replace(' ', ""),
        "[]"
    );
    assert_eq!(
        config.get_json("scouting/multicast/enabled").unwrap(),
        "false"
    );
}

/// `ASCENT_BUS_PEER_LISTEN` as the launcher sets it for its built-in nodes: three peers on
/// one router are each linked to the other two when `Bus::connect` returns, and a
/// lockstep-like exchange over the direct links loses nothing.
#[test]
fn peers_of_one_router_link_directly_before_connect_returns_and_lose_nothing() {
    let (router, endpoint) = loopback_router("mesh");
    let env = |k: &str| match k {
        "ASCENT_BUS_PEER_LISTEN" => Some("tcp/127.0.0.1:0".to_string()),
        "ASCENT_BUS_PEERS" => Some("2".to_string()),
        _ => None,
    };
    let cfg = BusConfig::client_with_env("mesh", std::slice::from_ref(&endpoint), env).unwrap();
    assert_eq!(cfg.mode, Mode::Peer);
    assert_eq!(cfg.expect_peers, Some(2));
    // Opened at once, as the launcher starts them: each waits for the others.
    let peers: Vec<Bus> = (0..3)
        .map(|_| {
            let c = cfg.clone();
            std::thread::spawn(move || Bus::connect(c).expect("a peer of the mesh"))
        })
        .collect::<Vec<_>>()
        .into_iter()
        .map(|h| h.join().unwrap())
        .collect();
    for p in &peers {
        assert_eq!(p.zenoh().info().peers_zid().wait().count(), 2);
    }
    // A round trip per step, as plant and tracker do: every step answered, in order.
    let (a, b) = (&peers[0], &peers[1]);
    let mut ping = a.publisher::<Command>(Topic::TrackerCommand).unwrap();
    let pings = b.subscriber::<Command>(Topic::TrackerCommand).unwrap();
    let mut pong = b.publisher::<Sensors>(Topic::PlantSensors).unwrap();
    let pongs = a.subscriber::<Sensors>(Topic::PlantSensors).unwrap();
    let recorder = router.subscriber::<Command>(Topic::TrackerCommand).unwrap();
    std::thread::sleep(Duration::from_millis(100)); // the subscriptions reach the others
    for step in 0..500u64 {
        let mut c = common::command();
        c.step = step;
        ping.put(&mut c).unwrap();
        assert_eq!(first(&pings).step, step);
        let mut s = common::sensors();
        s.step = step;
        pong.put(&mut s).unwrap();
        assert_eq!(first(&pongs).step, step);
    }
    // The router still gets every sample (the launcher records them).
    for step in 0..500u64 {
        assert_eq!(first(&recorder).step, step);
    }
}

#[test]
fn peer_links_are_refused_where_the_router_enforces_access_control_or_tls() {
    let endpoints = ["tcp/127.0.0.1:7447".to_string()];
    for extra in ["ASCENT_BUS_USER", "ASCENT_BUS_TLS_ROOT_CA"] {
        let env = |k: &str| match k {
            "ASCENT_BUS_PEER_LISTEN" => Some("tcp/127.0.0.1:0".to_string()),
            "ASCENT_BUS_USER" | "ASCENT_BUS_PASSWORD" if extra == "ASCENT_BUS_USER" => {
                Some("estimator".to_string())
            }
            "ASCENT_BUS_TLS_ROOT_CA" if extra == k => Some("ca.pem".to_string()),
            _ => None,
        };
        let err = BusConfig::client_with_env("s", &endpoints, env).unwrap_err();
        assert!(
            err.to_string().contains("ASCENT_BUS_PEER_LISTEN"),
            "{extra}: {err}"
        );
    }
    let env = |k: &str| match k {
        "ASCENT_BUS_PEER_LISTEN" => Some("tcp/127.0.0.1:0".to_string()),
        "ASCENT_BUS_PEERS" => Some("three".to_string()),
        _ => None,
    };
    let err = BusConfig::client_with_env("s", &endpoints, env).unwrap_err();
    assert!(err.to_string().contains("three"), "{err}");
    // Without it, a client as before.
    let cfg = BusConfig::client_with_env("s", &endpoints, |_| None).unwrap();
    assert_eq!((cfg.mode, cfg.expect_peers), (Mode::Client, None));
}
