//! `ascent plan`: solve the ascent problem offline (the off-board reference, or a
//! regeneration from a given state) and write it as JSON.

use crate::launch_file::Launch;
use anyhow::Context;
use ascent_model::ScaleFactors;
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::Ocp;
use ascent_planner::refine::{solve_refined, RefineSettings};
use ascent_planner::solution::{interval_errors, open_loop_drift, Trajectory};
use ascent_planner::sqp::{solve, SolveStats};

use crate::outputs::figures::Panel;
use ascent_planner::transcription::Transcription;
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;

/// A solve's result, refined or not.
struct Solved {
    w: Vec<f64>,
    stats: SolveStats,
}

#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// The launch file (its [planner] section and vehicle).
    pub launch_file: PathBuf,
    /// Plan from this state instead of the mission's take-off:
    /// h_m,s_m,v_mps,theta_deg,m_kg,phi,alpha_deg,t_s
    #[arg(long, value_delimiter = ',', num_args = 8, allow_hyphen_values = true)]
    pub from_state: Option<Vec<f64>>,
    /// Refine the mesh (hp) until every interval's re-integration error is below this.
    #[arg(long)]
    pub refine: Option<f64>,
    /// Where to write the solution (JSON).
    #[arg(long, default_value = "plan.json")]
    pub out: PathBuf,
}

pub fn run(args: &PlanArgs) -> anyhow::Result<()> {
    let launch = Launch::load(&args.launch_file)?;
    let cfg = &launch.spec.planner;
    let vehicle = Arc::new(launch.vehicle.clone());
    let mut ocp = Ocp::from_mission(vehicle.clone(), ScaleFactors::NOMINAL, &cfg.margins)?;
    if let Some(s) = &args.from_state {
        ocp.initial.h_m = s[0];
        ocp.initial.s_m = s[1];
        ocp.initial.v_mps = s[2];
        ocp.initial.theta_rad = s[3].to_radians();
        ocp.initial.m_kg = s[4];
        ocp.initial.throttle = Some(s[5]);
        ocp.initial.alpha_rad = Some(s[6].to_radians());
        ocp.initial.t0_s = s[7];
        ocp.validate().context("--from-state")?;
    }
    let mesh = Mesh::uniform(cfg.mesh_intervals, cfg.mesh_degree)?;
    let mut guess = cfg.guess;
    if let Some(s) = &args.from_state {
        guess.path_angle_peak_deg = guess.path_angle_peak_deg.max(s[3]);
    }
    let w0 = guess.vector(&Transcription::new(ocp.clone(), mesh.clone()));
    let (tr, r, passes) = match args.refine {
        Some(tol) => {
            anyhow::ensure!(
                tol.is_finite() && tol > 0.0,
                "--refine must be a positive tolerance"
            );
            let settings = RefineSettings {
                tolerance: tol,
                ..Default::default()
            };
            let (tr, w, stats, passes) = solve_refined(ocp, mesh, &w0, &cfg.cold, &settings)?;
            (tr, Solved { w, stats }, passes)
        }
        None => {
            let mut tr = Transcription::new(ocp, mesh);
            let r = solve(&mut tr, &w0, None, &cfg.cold);
            (
                tr,
                Solved {
                    w: r.w,
                    stats: r.stats,
                },
                Vec::new(),
            )
        }
    };
    let traj = Trajectory::from_vector(&tr, &r.w);
    let errors = interval_errors(&tr, &traj, 40);
    let drift = open_loop_drift(&tr, &traj, 40);
    let deg = |v: &[f64]| v.iter().map(|x| x.to_degrees()).collect::<Vec<f64>>();
    let out = json!({
        "status": r.stats.status,
        "message": r.stats.message,
        "final_time_s": traj.final_time_s(),
        "final_mass_kg": traj.final_mass_kg(),
        "iterations": r.stats.iterations,
        "qp_solves": r.stats.qp_solves,
        "solve_time_ms": r.stats.times.total_s * 1e3,
        "stats": r.stats,
        "mesh": { "intervals": tr.mesh.interval_count(), "fractions": tr.mesh.fractions(), "degrees": tr.mesh.degrees() },
        "interval_errors": errors,
        "refinement_passes": passes,
        "open_loop_drift": { "h_m": drift[0], "s_m": drift[1], "v_mps": drift[2], "theta_deg": drift[3].to_degrees(), "m_kg": drift[4] },
        "trajectory": {
            "t_s": traj.t_s, "h_m": traj.h_m, "s_m": traj.s_m, "v_mps": traj.v_mps,
            "theta_deg": deg(&traj.theta_rad), "m_kg": traj.m_kg, "phi": traj.throttle,
            "alpha_deg": deg(&traj.alpha_rad), "phi_rate_per_s": traj.throttle_rate_per_s,
            "alpha_rate_deg_s": deg(&traj.alpha_rate_rad_s),
        },
    });
    std::fs::write(&args.out, serde_json::to_string_pretty(&out)?)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let svg = args.out.with_extension("svg");
    let xy = |v: &[f64], scale: f64| {
        traj.t_s
            .iter()
            .zip(v)
            .map(|(t, y)| (*t, y * scale))
            .collect::<Vec<_>>()
    };
    let deg = 180.0 / std::f64::consts::PI;
    crate::outputs::figures::write_panels(
        &svg,
        "t [s]",
        &[
            Panel {
                title: "altitude",
                y_label: "h [km]",
                series: vec![("h", xy(&traj.h_m, 1e-3))],
            },
            Panel {
                title: "velocity",
                y_label: "v [m/s]",
                series: vec![("v", xy(&traj.v_mps, 1.0))],
            },
            Panel {
                title: "path angle",
                y_label: "theta [deg]",
                series: vec![("theta", xy(&traj.theta_rad, deg))],
            },
            Panel {
                title: "mass",
                y_label: "m [t]",
                series: vec![("m", xy(&traj.m_kg, 1e-3))],
            },
            Panel {
                title: "throttle",
                y_label: "phi",
                series: vec![("phi", xy(&traj.throttle, 1.0))],
            },
            Panel {
                title: "angle of attack",
                y_label: "alpha [deg]",
                series: vec![("alpha", xy(&traj.alpha_rad, deg))],
            },
        ],
        2,
    )?;
    println!(
        "{:?}: final mass {:.1} kg, t_f {:.2} s, {} iterations, {} QPs, {:.0} ms; worst interval error {:.1e}; written to {} (plot: {})",
        r.stats.status,
        traj.final_mass_kg(),
        traj.final_time_s(),
        r.stats.iterations,
        r.stats.qp_solves,
        r.stats.times.total_s * 1e3,
        errors.iter().cloned().fold(0.0, f64::max),
        args.out.display(),
        args.out.with_extension("svg").display()
    );
    Ok(())
}
