//! `ascent faults <launch.toml> --drop-sensors 0,0.1,0.2 --delay-references-s 0,0.5`: fly a
//! realtime launch file once per combination of the message faults (the launch file's
//! `[faults] drop_sensors` and `delay_references_s` replaced) and print the terminal errors as
//! a table, also written as `<out>/faults_table.json`.

use crate::launch_file::{Launch, Mode};
use anyhow::{bail, Context};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct FaultsArgs {
    /// A realtime launch file (e.g. launch/examples/realtime.toml).
    pub launch_file: PathBuf,
    /// Shares of the Sensors frames the estimator never sees.
    #[arg(long, value_delimiter = ',', default_value = "0,0.1,0.2")]
    pub drop_sensors: Vec<f64>,
    /// Delays [s] with which the tracker applies references.
    #[arg(long, value_delimiter = ',', default_value = "0,0.5")]
    pub delay_references_s: Vec<f64>,
    /// Run folder root: each combination writes <out>/drop<D>_delay<S>/.
    #[arg(long, default_value = "runs/faults")]
    pub out: PathBuf,
}

/// One cell of the table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FaultCell {
    pub drop_sensors: f64,
    pub delay_references_s: f64,
    pub completed: bool,
    pub end_reason: String,
    pub altitude_m: f64,
    pub velocity_mps: f64,
    pub path_angle_deg: f64,
    pub failed_regenerations: usize,
}

pub fn run(args: &FaultsArgs) -> anyhow::Result<()> {
    let base = Launch::load(&args.launch_file)?;
    if base.spec.session.mode != Mode::Realtime {
        bail!(
            "{}: message faults need [session] mode = \"realtime\"",
            args.launch_file.display()
        );
    }
    for &d in &args.drop_sensors {
        if !(d.is_finite() && (0.0..1.0).contains(&d)) {
            bail!("--drop-sensors: {d} is not within [0, 1)");
        }
    }
    for &d in &args.delay_references_s {
        if !(d.is_finite() && d >= 0.0) {
            bail!("--delay-references-s: {d} is not a number >= 0");
        }
    }
    let mut cells = Vec::new();
    for &drop in &args.drop_sensors {
        for &delay in &args.delay_references_s {
            let mut launch = base.clone();
            launch.spec.faults.drop_sensors = drop;
            launch.spec.faults.delay_references_s = delay;
            let dir = args.out.join(format!("drop{drop}_delay{delay}"));
            eprintln!(
                "drop_sensors {drop}, delay_references_s {delay}: {}",
                dir.display()
            );
            let s = crate::session::bus::run_over_bus(&launch, &dir, None, true)
                .with_context(|| format!("drop_sensors {drop}, delay_references_s {delay}"))?;
            cells.push(FaultCell {
                drop_sensors: drop,
                delay_references_s: delay,
                completed: s.completed,
                end_reason: s.end_reason.clone(),
                altitude_m: s.terminal_error.altitude_m,
                velocity_mps: s.terminal_error.velocity_mps,
                path_angle_deg: s.terminal_error.path_angle_deg,
                failed_regenerations: s.failed_regenerations,
            });
        }
    }
    println!("{}", table(&cells));
    std::fs::create_dir_all(&args.out)?;
    let p = args.out.join("faults_table.json");
    std::fs::write(&p, serde_json::to_string_pretty(&cells)?)
        .with_context(|| format!("cannot write {}", p.display()))?;
    Ok(())
}

/// The cells as a Markdown table.
pub fn table(cells: &[FaultCell]) -> String {
    let mut t = String::from(
        "| drop_sensors | delay_references_s [s] | completed | Δh [m] | Δv [m/s] | Δθ [°] | failed regenerations |\n|---|---|---|---|---|---|---|\n",
    );
    for c in cells {
        t.push_str(&format!(
            "| {} | {} | {} | {:+.3} | {:+.3} | {:+.4} | {} |\n",
            c.drop_sensors,
            c.delay_references_s,
            if c.completed { "yes" } else { "no" },
            c.altitude_m,
            c.velocity_mps,
            c.path_angle_deg,
            c.failed_regenerations
        ));
    }
    t
}
