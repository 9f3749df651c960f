//! The floor of the bus's latency on this machine, to read the sessions' Sensors → Command
//! round trip against (three hops: plant → estimator → tracker → plant).
//!
//! `cargo run --release -p ascent-msgs --example bus_ping [-- PINGS]` opens a router on a
//! loopback port as the launcher's embedded one does, starts itself again as a second
//! process, and the two join as peers with a direct link (as the nodes of a session on one
//! host do, `ASCENT_BUS_PEER_LISTEN`). The first publishes a 256-byte sample, the second
//! answers it on another key from its subscriber's channel, and the first times the round
//! trip: two hops, each publisher → Zenoh → socket → Zenoh → subscriber channel → the
//! receiving thread, as in a node. It prints the round trip's median and tail, and a hop's.
//! With `--in-callback` the second process answers in its subscriber's callback, on
//! Zenoh's receiving thread, as the node runtime steps an input (session 28): the
//! difference is what one hand-over to another thread costs.
use ascent_msgs::bus::{Bus, BusConfig, Mode};
use ascent_msgs::keys::SessionName;
use std::time::{Duration, Instant};
use zenoh::Wait;

const PING: &str = "ascent/bench/ping";
const PONG: &str = "ascent/bench/pong";
const WARM_UP: usize = 500;

type Failure = Box<dyn std::error::Error + Send + Sync>;

fn main() -> Result<(), Failure> {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("echo") {
        return echo(&args[2], args.get(3).is_some());
    }
    let in_callback = args.iter().any(|a| a == "--in-callback");
    let pings: usize = args
        .iter()
        .skip(1)
        .find(|a| !a.starts_with("--"))
        .map_or(Ok(10_000), |n| n.parse())?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let router_at = format!("tcp/127.0.0.1:{port}");
    let _router = Bus::connect(
        BusConfig::new(SessionName::new("bench")?)
            .mode(Mode::Router)
            .listen(router_at.clone()),
    )?;
    let mut child = std::process::Command::new(std::env::current_exe()?);
    child.args(["echo", &router_at]);
    if in_callback {
        child.arg("in-callback");
    }
    let mut child = child.spawn()?;
    let bus = peer(&router_at)?;
    let z = bus.zenoh();
    let pong = z.declare_subscriber(PONG).wait()?;
    let ping = z.declare_publisher(PING).wait()?;
    // The echo side is up once it answers.
    let payload = vec![0u8; 256];
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        ping.put(payload.clone()).wait()?;
        if pong.recv_timeout(Duration::from_millis(50))?.is_some() {
            break;
        }
        if Instant::now() > deadline {
            return Err("the echo process did not answer within 10 s".into());
        }
    }
    while pong.try_recv()?.is_some() {}
    let mut rt_us = Vec::with_capacity(pings);
    for i in 0..WARM_UP + pings {
        let t = Instant::now();
        ping.put(payload.clone()).wait()?;
        pong.recv_timeout(Duration::from_secs(5))?
            .ok_or("no answer within 5 s")?;
        if i >= WARM_UP {
            rt_us.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    child.kill()?;
    child.wait()?;
    rt_us.sort_by(f64::total_cmp);
    let at = |p: f64| rt_us[((rt_us.len() - 1) as f64 * p).round() as usize];
    let answered = if in_callback {
        "in the subscriber's callback"
    } else {
        "from the subscriber's channel"
    };
    println!("{pings} round trips of 256 bytes between two processes (peers with a direct link), answered {answered}:");
    println!(
        "  round trip µs: p50 {:.0}, p90 {:.0}, p99 {:.0}, max {:.0}; a hop's median {:.0} µs",
        at(0.5),
        at(0.9),
        at(0.99),
        at(1.0),
        at(0.5) / 2.0
    );
    Ok(())
}

/// A peer of the router at `router_at`, listening on loopback for the direct link.
fn peer(router_at: &str) -> Result<Bus, Failure> {
    let mut cfg = BusConfig::new(SessionName::new("bench")?)
        .mode(Mode::Peer)
        .connect(router_at)
        .listen("tcp/127.0.0.1:0");
    cfg.expect_peers = Some(1);
    Ok(Bus::connect(cfg)?)
}

/// The second process: answer every ping with its bytes, from the subscriber's channel or
/// in its callback.
fn echo(router_at: &str, in_callback: bool) -> Result<(), Failure> {
    let bus = peer(router_at)?;
    let z = bus.zenoh();
    let pong = z.declare_publisher(PONG).wait()?;
    if in_callback {
        let _ping = z
            .declare_subscriber(PING)
            .callback(move |sample| {
                let _ = pong.put(sample.payload().clone()).wait();
            })
            .wait()?;
        // The parent kills this process once it has its round trips.
        loop {
            std::thread::park();
        }
    }
    let ping = z.declare_subscriber(PING).wait()?;
    while let Ok(sample) = ping.recv() {
        pong.put(sample.payload().clone()).wait()?;
    }
    Ok(())
}
