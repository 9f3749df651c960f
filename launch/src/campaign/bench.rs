//! `ascent bench campaign`: cases per minute per core of a small campaign, flown by 1 and by
//! 2 local workers, in process and as full multi-process sessions.

use super::coordinator::BusPlan;
use super::file::{Campaign, CampaignMode};
use std::path::Path;

/// One measured configuration.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Throughput {
    pub mode: &'static str,
    pub workers: usize,
    pub cases: usize,
    /// From the first hand-out to the last result [s].
    pub wall_time_s: f64,
    pub cases_per_minute: f64,
    /// Per core used: the workers, at most the machine's cores.
    pub cases_per_minute_per_core: f64,
}

pub fn run(file: &Path, cases: usize, max_workers: usize) -> anyhow::Result<Vec<Throughput>> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut out = Vec::new();
    for (mode, label) in [
        (CampaignMode::Inprocess, "in process"),
        (
            CampaignMode::Bus,
            "multi-process (lockstep, 4 node processes per case)",
        ),
    ] {
        let mut by_workers: Vec<f64> = Vec::new();
        for workers in 1..=max_workers {
            let mut c = Campaign::load(file)?;
            c.spec.campaign.cases = cases;
            c.spec.campaign.mode = mode;
            let dir = std::env::temp_dir().join(format!(
                "ascent-bench-campaign-{}-{workers}-{}",
                std::process::id(),
                mode as u8
            ));
            let plan = BusPlan {
                connect: None,
                listen: Vec::new(),
                local_workers: workers,
                quiet: true,
            };
            let r = super::fly(&c, &dir, &plan, false)?;
            let bad = r
                .records
                .iter()
                .filter(|x| x.outcome != "completed")
                .count();
            let wall = r.summary.bus.wall_time_s;
            let rate = cases as f64 / (wall / 60.0);
            let t = Throughput {
                mode: label,
                workers,
                cases,
                wall_time_s: wall,
                cases_per_minute: rate,
                cases_per_minute_per_core: rate / workers.min(cores) as f64,
            };
            println!(
                "{label}, {workers} worker(s): {cases} cases in {wall:.1} s = {rate:.1} cases/min, {:.1} cases/min/core{}",
                t.cases_per_minute_per_core,
                if bad > 0 {
                    format!(" ({bad} not completed)")
                } else {
                    String::new()
                }
            );
            by_workers.push(rate);
            out.push(t);
            let _ = std::fs::remove_dir_all(&dir);
        }
        if by_workers.len() >= 2 {
            println!(
                "{label}: {} workers run {:.2}x the cases/min of 1 ({cores} logical cores)",
                by_workers.len(),
                by_workers[by_workers.len() - 1] / by_workers[0]
            );
        }
    }
    Ok(out)
}
