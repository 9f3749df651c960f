//! A standalone router process: what nodes on other hosts attach to.

use ascent_msgs::bus::{Bus, BusConfig, Mode};
use ascent_msgs::keys::SessionName;

/// Open a router listening on `listen` and keep it until the process is ended.
pub fn run_forever(listen: Vec<String>) -> anyhow::Result<()> {
    let mut cfg = BusConfig::new(SessionName::new("router")?).mode(Mode::Router);
    for e in &listen {
        cfg = cfg.listen(e.clone());
    }
    let _bus = Bus::connect(cfg)?;
    eprintln!("router listening on {}", listen.join(", "));
    loop {
        std::thread::sleep(std::time::Duration::from_secs(3600));
    }
}
