//! What the two bus sessions — the guidance session ([`super::bus`]) and the scripted open
//! loop ([`super::scripted`]) — share to set up: the run folder and the files the nodes read,
//! the bus (the embedded router or a router given with `--connect`), a node's command line,
//! and the wait for the nodes' liveliness tokens.

use anyhow::Context;
use ascent_msgs::bus::{AliveEvent, AliveWatch, Bus, BusConfig, Mode};
use ascent_msgs::keys::{NodeName, SessionName};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Pick a free TCP port on loopback for the embedded router.
pub fn free_loopback_port() -> anyhow::Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").context("cannot bind a loopback port")?;
    Ok(l.local_addr()?.port())
}

/// Create the run folder.
pub fn create_run_folder(run_dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(run_dir)
        .with_context(|| format!("cannot create the run folder {}", run_dir.display()))
}

/// Write `file` into the run folder; its path (what a node's `--config` names).
pub fn write_run_file(run_dir: &Path, file: &str, text: String) -> anyhow::Result<PathBuf> {
    let p = run_dir.join(file);
    std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?;
    Ok(p)
}

/// The launcher's bus and the endpoint the nodes connect to: a client of the router at
/// `connect`, or else the embedded router `router` listening on a free loopback port with
/// `scheme` (`tcp` or `tls`).
pub fn open_bus(
    session: SessionName,
    connect: Option<&str>,
    router: BusConfig,
    scheme: &str,
) -> anyhow::Result<(Bus, String)> {
    Ok(match connect {
        Some(e) => (
            Bus::connect(
                BusConfig::new(session)
                    .mode(Mode::Client)
                    .connect(e.to_string()),
            )?,
            e.to_string(),
        ),
        None => {
            let endpoint = format!("{scheme}/127.0.0.1:{}", free_loopback_port()?);
            (Bus::connect(router.listen(endpoint.clone()))?, endpoint)
        }
    })
}

/// The start of every node's command line: `node <name> --session <session> --connect
/// <endpoint>`.
pub fn node_args(node: &str, session: &str, endpoint: &str) -> Vec<String> {
    vec![
        "node".into(),
        node.into(),
        "--session".into(),
        session.into(),
        "--connect".into(),
        endpoint.into(),
    ]
}

/// Wait for the liveliness tokens of `nodes`, calling `check` (are the processes still
/// running?) before each 20 ms wait. The nodes still missing at `deadline` (none: all came).
pub fn wait_for_liveliness<'a>(
    watch: &AliveWatch,
    nodes: &[&'a str],
    deadline: Instant,
    mut check: impl FnMut() -> anyhow::Result<()>,
) -> anyhow::Result<Vec<&'a str>> {
    let mut alive: Vec<&str> = Vec::new();
    while alive.len() < nodes.len() {
        check()?;
        if let Some(AliveEvent::Alive(n)) = watch.recv_timeout(Duration::from_millis(20))? {
            if let Some(x) = nodes
                .iter()
                .find(|x| NodeName::new(**x).ok().as_ref() == Some(&n))
            {
                if !alive.contains(x) {
                    alive.push(x);
                }
            }
        }
        if Instant::now() > deadline {
            return Ok(nodes
                .iter()
                .copied()
                .filter(|n| !alive.contains(n))
                .collect());
        }
    }
    Ok(Vec::new())
}
