//! `ascent run <launch file>`: the open-loop scripted session (a `[script]`), or the closed
//! loop — every node its own process on the bus (lockstep), or in process.

use crate::launch_file::{Launch, Mode};
use crate::outputs::summary::Summary;
use crate::session::in_process;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

pub struct RunRequest {
    pub launch_file: PathBuf,
    pub out: Option<PathBuf>,
    pub connect: Option<String>,
    /// Override the launch file's mode with in-process stepping.
    pub in_process: bool,
    /// The built-in nodes as tasks of one process (`[session] one_process`).
    pub one_process: bool,
    pub quiet: bool,
}

pub fn run(req: &RunRequest) -> anyhow::Result<Option<Summary>> {
    let mut launch = Launch::load(&req.launch_file)?;
    if req.one_process {
        launch.share_one_process()?;
    }
    if launch.spec.script.is_some() {
        let opts = crate::session::scripted::RunOptions {
            out_dir: req.out.clone(),
            connect: req.connect.clone(),
            progress: !req.quiet,
            ..Default::default()
        };
        let summary = crate::session::scripted::run_session(&launch, &opts)?;
        crate::session::scripted::print_summary(&summary);
        return Ok(None);
    }
    let name = launch.spec.session.name.clone();
    let run_dir = req
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&name));
    let in_process = req.in_process || launch.spec.session.mode == Mode::Inprocess;
    if in_process && !launch.spec.faults.is_empty() {
        anyhow::bail!(
            "{}: [faults] needs a bus session (lockstep or realtime): in process there are no node processes or messages to fault",
            req.launch_file.display()
        );
    }
    let summary = if in_process {
        run_in_process(&launch, &run_dir, req.quiet)?
    } else {
        crate::session::bus::run_over_bus(&launch, &run_dir, req.connect.as_deref(), req.quiet)?
    };
    if !req.quiet {
        summary.print();
    }
    Ok(Some(summary))
}

pub fn run_in_process(
    launch: &Launch,
    run_dir: &std::path::Path,
    quiet: bool,
) -> anyhow::Result<Summary> {
    let wall = Instant::now();
    let vehicle = Arc::new(launch.vehicle.clone());
    let mut last = 0.0;
    let result = in_process::run(vehicle, &launch.loop_config(), |row| {
        if !quiet && row.t_s >= last + 10.0 {
            last = row.t_s;
            eprint!(
                "\r  t = {:>7.2} s  h = {:>8.0} m  v = {:>7.1} m/s",
                row.t_s, row.h_m, row.v_mps
            );
        }
    })?;
    if !quiet {
        eprintln!();
    }
    let summary = Summary::new(
        &launch.spec.session.name,
        "inprocess",
        launch.vehicle.m0,
        &result,
        wall.elapsed().as_secs_f64(),
        run_dir,
    );
    crate::outputs::summary::complete_and_write(launch, run_dir, summary, &result)
}
