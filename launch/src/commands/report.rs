//! `ascent report <folder or launch files>`: fly a set of launch files (in process by
//! default, `--bus` for full multi-process sessions) and print their terminal errors beside
//! the paper's Tables 5 and 6 where the paper has a value for that case.

use crate::commands::run::{run, RunRequest};
use anyhow::Context;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// Launch files, or folders of them (e.g. launch/paper/table5/).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Run folder root: each case writes <out>/<session>.
    #[arg(long, default_value = "runs/report")]
    pub out: PathBuf,
    /// Every node its own process on the bus (lockstep) instead of in process.
    #[arg(long)]
    pub bus: bool,
}

/// Tang, Li & Zhang (2021), Tables 5 and 6: (Δh m, Δv m/s, Δθ deg) by session name.
pub fn paper_value(session: &str) -> Option<(&'static str, [f64; 3])> {
    Some(match session {
        "table5-mpm" => ("Table 5 (-,+,-)", [0.014, -0.243, 0.001]),
        "table5-mpp" => ("Table 5 (-,+,+)", [-0.081, -0.714, 0.030]),
        "table5-ppp" => ("Table 5 (+,+,+)", [-0.007, -0.478, 0.066]),
        "table5-ppm" => ("Table 5 (+,+,-)", [-0.019, -0.461, 0.042]),
        "table5-mmp" => ("Table 5 (-,-,+)", [-0.052, -0.609, 0.042]),
        "table5-mmm" => ("Table 5 (-,-,-)", [-0.086, -0.270, 0.025]),
        "table5-pmp" => ("Table 5 (+,-,+)", [-0.153, -0.720, 0.047]),
        "table5-pmm" => ("Table 5 (+,-,-)", [-0.023, -0.578, 0.006]),
        "table6-tr05" | "table3" => ("Table 6 T_r 5 s", [0.014, -0.243, 0.001]),
        "table6-tr10" => ("Table 6 T_r 10 s", [-0.046, -0.403, 0.079]),
        "table6-tr15" => ("Table 6 T_r 15 s", [0.477, -0.481, 0.011]),
        _ => return None,
    })
}

pub fn run_report(args: &ReportArgs) -> anyhow::Result<()> {
    let mut files = Vec::new();
    for p in &args.inputs {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot list {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect();
            v.sort();
            files.extend(v);
        } else {
            files.push(p.clone());
        }
    }
    let mut lines = Vec::new();
    for f in &files {
        let launch = crate::launch_file::Launch::load(f)?;
        let name = launch.spec.session.name.clone();
        eprintln!("{}: {name}", f.display());
        let res = run(&RunRequest {
            launch_file: f.clone(),
            out: Some(args.out.join(&name)),
            connect: None,
            in_process: !args.bus,
            one_process: false,
            quiet: true,
        });
        let line = match res {
            Ok(Some(s)) => {
                let e = s.terminal_error;
                let paper = paper_value(&name)
                    .map(|(label, v)| {
                        format!("{label:<17} {:>+8.3} {:>+8.3} {:>+8.3}", v[0], v[1], v[2])
                    })
                    .unwrap_or_default();
                format!(
                    "{name:<18} {:>9} {:>+9.3} {:>+9.3} {:>+8.4} {:>7.1} {:>3}/{:<3} {:>6.0} | {paper}",
                    if s.completed { "yes" } else { "NO" },
                    e.altitude_m,
                    e.velocity_mps,
                    e.path_angle_deg,
                    s.final_time_s,
                    s.failed_regenerations,
                    s.regenerations.len().saturating_sub(1),
                    s.regeneration_solve_ms_median,
                )
            }
            Ok(None) => format!("{name:<18} (open-loop session)"),
            Err(e) => format!("{name:<18} FAILED: {e:#}"),
        };
        println!("{line}");
        lines.push(line);
    }
    println!();
    println!(
        "{:<18} {:>9} {:>9} {:>9} {:>8} {:>7} {:>7} {:>6} | {:<17} {:>8} {:>8} {:>8}",
        "case",
        "completed",
        "Δh [m]",
        "Δv [m/s]",
        "Δθ [°]",
        "t_f [s]",
        "failed",
        "med ms",
        "paper",
        "Δh",
        "Δv",
        "Δθ"
    );
    for l in &lines {
        println!("{l}");
    }
    Ok(())
}
