//! `ascent vehicle`: the atmosphere and every model quantity at one flight condition, as
//! JSON — how a user checks their own vehicle data against the default one.

use ascent_model::dynamics::{
    derivatives, forces, overloads, tracking_accelerations, Control, State,
};
use ascent_model::{Bias, ModelParams, Vehicle};
use serde_json::json;

#[derive(clap::Args, Debug)]
pub struct VehicleArgs {
    /// Vehicle folder (or its vehicle.toml); the default vehicle if omitted.
    #[arg(long)]
    pub vehicle: Option<std::path::PathBuf>,
    /// Altitude [m].
    #[arg(long, default_value_t = 0.0)]
    pub altitude_m: f64,
    /// Velocity [m/s].
    #[arg(long, default_value_t = 80.0)]
    pub velocity_mps: f64,
    /// Angle of attack [deg].
    #[arg(long, default_value_t = 0.0)]
    pub alpha_deg: f64,
    /// Throttle coefficient φ.
    #[arg(long, default_value_t = 1.0)]
    pub throttle: f64,
    /// Mass [kg] (for accelerations and overloads); take-off mass if omitted.
    #[arg(long)]
    pub mass_kg: Option<f64>,
    /// Flight-path angle [deg] (for the state derivatives).
    #[arg(long, default_value_t = 0.0)]
    pub path_angle_deg: f64,
    /// Relative biases of the true model (Tables 3/4), e.g. --bias-density -0.3.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub bias_density: f64,
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub bias_lift: f64,
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub bias_drag: f64,
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub bias_isp: f64,
}

pub fn run(args: &VehicleArgs) -> anyhow::Result<()> {
    let veh = match &args.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    };
    for (name, v) in [
        ("--altitude-m", args.altitude_m),
        ("--velocity-mps", args.velocity_mps),
        ("--alpha-deg", args.alpha_deg),
        ("--throttle", args.throttle),
        ("--path-angle-deg", args.path_angle_deg),
    ] {
        anyhow::ensure!(v.is_finite(), "{name} must be a finite number, found {v}");
    }
    anyhow::ensure!(args.velocity_mps > 0.0, "--velocity-mps must be positive");
    let (h_lo, h_hi) = veh.atmosphere.range_m();
    anyhow::ensure!(
        (h_lo..=h_hi).contains(&args.altitude_m),
        "--altitude-m {} is outside the atmosphere table [{h_lo}, {h_hi}] m",
        args.altitude_m
    );
    let m = args.mass_kg.unwrap_or(veh.m0);
    anyhow::ensure!(m.is_finite() && m > 0.0, "--mass-kg must be positive");
    let bias = Bias {
        density: args.bias_density,
        lift: args.bias_lift,
        drag: args.bias_drag,
        isp: args.bias_isp,
    };
    let p = ModelParams::truth(bias);
    let u = Control {
        throttle: args.throttle,
        alpha: args.alpha_deg.to_radians(),
    };
    let f = forces(&veh, &p, args.altitude_m, args.velocity_mps, &u);
    let (nx, ny) = overloads(&veh, &f, m, u.alpha);
    let (a_v, a_theta) = tracking_accelerations(&f, m, u.alpha);
    let x = State {
        h: args.altitude_m,
        s: 0.0,
        v: args.velocity_mps,
        theta: args.path_angle_deg.to_radians(),
        m,
    };
    let d = derivatives(&veh, &p, &x, &u);
    let l = &veh.limits;
    let warnings: Vec<String> = [
        (f.mach < l.mach_min || f.mach > l.mach_max).then(|| {
            format!(
                "Mach {:.3} outside the tables' validity [{}, {}]: coefficients are clamped",
                f.mach, l.mach_min, l.mach_max
            )
        }),
        (u.alpha < l.alpha_min_rad || u.alpha > l.alpha_max_rad).then(|| {
            format!(
                "alpha {} deg outside Table 2's range: coefficients are clamped",
                args.alpha_deg
            )
        }),
        (u.throttle < l.throttle_min || u.throttle > l.throttle_max)
            .then(|| format!("throttle {} outside Table 2's range", u.throttle)),
    ]
    .into_iter()
    .flatten()
    .collect();
    let out = json!({
        "vehicle": veh.source.display().to_string(),
        "input": {
            "altitude_m": args.altitude_m, "velocity_mps": args.velocity_mps, "alpha_deg": args.alpha_deg,
            "throttle": args.throttle, "mass_kg": m, "path_angle_deg": args.path_angle_deg,
            "bias": { "density": bias.density, "lift": bias.lift, "drag": bias.drag, "isp": bias.isp },
        },
        "atmosphere": {
            "density_kg_m3": f.rho,
            "temperature_k": veh.atmosphere.temperature(args.altitude_m),
            "pressure_pa": veh.atmosphere.pressure(args.altitude_m) * (1.0 + bias.density),
            "speed_of_sound_mps": f.speed_of_sound,
        },
        "mach": f.mach,
        "dynamic_pressure_pa": f.q,
        "cl": f.cl, "cd": f.cd, "ca": f.ca, "isp_s": f.isp,
        "lift_n": f.lift, "drag_n": f.drag, "thrust_n": f.thrust,
        "fuel_flow_kg_s": f.fuel_flow,
        "gravity_mps2": f.gravity,
        "thrust_to_weight": f.thrust / (m * veh.g0),
        "overload_x_g": nx, "overload_y_g": ny,
        "a_v_mps2": a_v, "a_theta_mps2": a_theta,
        "derivatives": {
            "h_dot_mps": d.h, "s_dot_mps": d.s, "v_dot_mps2": d.v,
            "theta_dot_deg_s": d.theta.to_degrees(), "m_dot_kg_s": d.m,
        },
        "warnings": warnings,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
