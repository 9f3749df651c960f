//! A solved trajectory in SI units, and its independent checks: re-integration of the
//! dynamics across every mesh interval (GPOPS-II's relative error estimate) and across
//! the whole flight (open loop).

use crate::transcription::{Transcription, RATE_UNITS, TIME_UNIT};
use ascent_model::dynamics::{derivatives, Control, State};
use ascent_model::ModelParams;

/// The trajectory at the mesh nodes (SI, radians).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Trajectory {
    pub t_s: Vec<f64>,
    pub h_m: Vec<f64>,
    pub s_m: Vec<f64>,
    pub v_mps: Vec<f64>,
    pub theta_rad: Vec<f64>,
    pub m_kg: Vec<f64>,
    pub throttle: Vec<f64>,
    pub alpha_rad: Vec<f64>,
    /// Rates at the collocation nodes; the final node repeats the last value.
    pub throttle_rate_per_s: Vec<f64>,
    pub alpha_rate_rad_s: Vec<f64>,
}

impl Trajectory {
    pub fn from_vector(tr: &Transcription, w: &[f64]) -> Self {
        let u = tr.state_units();
        let t0 = tr.ocp.initial.t0_s;
        let tf = t0 + w[tr.t()] * TIME_UNIT;
        let t_s = tr.mesh.node_times(t0, tf);
        let col = |r: usize| {
            (0..tr.n_nodes)
                .map(|j| w[tr.x(j, r)] * u[r])
                .collect::<Vec<f64>>()
        };
        let rate = |c: usize| {
            let mut v: Vec<f64> = (0..tr.n_coll)
                .map(|i| w[tr.u(i, c)] * RATE_UNITS[c])
                .collect();
            v.push(*v.last().unwrap_or(&0.0));
            v
        };
        Trajectory {
            t_s,
            h_m: col(0),
            s_m: col(1),
            v_mps: col(2),
            theta_rad: col(3),
            m_kg: col(4),
            throttle: col(5),
            alpha_rad: col(6),
            throttle_rate_per_s: rate(0),
            alpha_rate_rad_s: rate(1),
        }
    }

    pub fn final_mass_kg(&self) -> f64 {
        *self.m_kg.last().unwrap_or(&f64::NAN)
    }
    pub fn final_time_s(&self) -> f64 {
        *self.t_s.last().unwrap_or(&f64::NAN)
    }
}

fn rk4(
    p: &ModelParams,
    tr: &Transcription,
    x: &State<f64>,
    c: (Control<f64>, Control<f64>, Control<f64>),
    dt: f64,
) -> State<f64> {
    let veh = &tr.ocp.vehicle;
    let add = |a: &State<f64>, k: &State<f64>, h: f64| State {
        h: a.h + h * k.h,
        s: a.s + h * k.s,
        v: a.v + h * k.v,
        theta: a.theta + h * k.theta,
        m: a.m + h * k.m,
    };
    let k1 = derivatives(veh, p, x, &c.0);
    let k2 = derivatives(veh, p, &add(x, &k1, 0.5 * dt), &c.1);
    let k3 = derivatives(veh, p, &add(x, &k2, 0.5 * dt), &c.1);
    let k4 = derivatives(veh, p, &add(x, &k3, dt), &c.2);
    State {
        h: x.h + dt / 6.0 * (k1.h + 2.0 * k2.h + 2.0 * k3.h + k4.h),
        s: x.s + dt / 6.0 * (k1.s + 2.0 * k2.s + 2.0 * k3.s + k4.s),
        v: x.v + dt / 6.0 * (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v),
        theta: x.theta + dt / 6.0 * (k1.theta + 2.0 * k2.theta + 2.0 * k3.theta + k4.theta),
        m: x.m + dt / 6.0 * (k1.m + 2.0 * k2.m + 2.0 * k3.m + k4.m),
    }
}

/// The command φ(t), α(t) inside one interval: its own Lagrange polynomials through the
/// interval's support nodes (φ and α are states of the extended system).
struct IntervalControl<'a> {
    lgr: &'a crate::lgr::LgrInterval,
    phi: Vec<f64>,
    alpha: Vec<f64>,
    t_a: f64,
    t_b: f64,
}

impl<'a> IntervalControl<'a> {
    fn new(tr: &'a Transcription, traj: &Trajectory, k: usize) -> Self {
        let (n, off) = (tr.mesh.degrees()[k], tr.mesh.offset(k));
        IntervalControl {
            lgr: tr.mesh.lgr(k),
            phi: (0..=n).map(|l| traj.throttle[off + l]).collect(),
            alpha: (0..=n).map(|l| traj.alpha_rad[off + l]).collect(),
            t_a: traj.t_s[off],
            t_b: traj.t_s[off + n],
        }
    }

    fn at(&self, t: f64) -> Control<f64> {
        let tau = 2.0 * (t - self.t_a) / (self.t_b - self.t_a) - 1.0;
        Control {
            throttle: self.lgr.interpolate(&self.phi, tau),
            alpha: self.lgr.interpolate(&self.alpha, tau),
        }
    }
}

/// `steps` RK4 steps from t0 to t1 with the command `control(t)`.
fn sweep(
    p: &ModelParams,
    tr: &Transcription,
    mut x: State<f64>,
    control: &dyn Fn(f64) -> Control<f64>,
    t0: f64,
    t1: f64,
    steps: usize,
) -> State<f64> {
    let dt = (t1 - t0) / steps as f64;
    for i in 0..steps {
        let t = t0 + i as f64 * dt;
        x = rk4(
            p,
            tr,
            &x,
            (control(t), control(t + 0.5 * dt), control(t + dt)),
            dt,
        );
    }
    x
}

/// Relative error of each mesh interval: integrate (1)/(16) across the interval from the
/// solution's state at its start, with φ(t), α(t) from the interval's own polynomial, and
/// compare with the collocated states at every node of the interval,
/// e = max |x_int − x_col| / (1 + max |x_col|) per state (as GPOPS-II does), in SI.
pub fn interval_errors(tr: &Transcription, traj: &Trajectory, substeps: usize) -> Vec<f64> {
    let p = ModelParams::reference(tr.ocp.factors);
    let mesh = &tr.mesh;
    let mut errors = Vec::with_capacity(mesh.interval_count());
    for k in 0..mesh.interval_count() {
        let n = mesh.degrees()[k];
        let off = mesh.offset(k);
        let t_a = traj.t_s[off];
        let ic = IntervalControl::new(tr, traj, k);
        let control = |t: f64| ic.at(t);
        let mut x = State {
            h: traj.h_m[off],
            s: traj.s_m[off],
            v: traj.v_mps[off],
            theta: traj.theta_rad[off],
            m: traj.m_kg[off],
        };
        let scale: [f64; 5] = std::array::from_fn(|r| {
            1.0 + (0..=n)
                .map(|l| {
                    [
                        traj.h_m[off + l],
                        traj.s_m[off + l],
                        traj.v_mps[off + l],
                        traj.theta_rad[off + l],
                        traj.m_kg[off + l],
                    ][r]
                        .abs()
                })
                .fold(0.0, f64::max)
        });
        let mut worst: f64 = 0.0;
        let mut t = t_a;
        for l in 1..=n {
            let t_next = traj.t_s[off + l];
            x = sweep(&p, tr, x, &control, t, t_next, substeps);
            t = t_next;
            let col = [
                traj.h_m[off + l],
                traj.s_m[off + l],
                traj.v_mps[off + l],
                traj.theta_rad[off + l],
                traj.m_kg[off + l],
            ];
            let xi = x.to_array();
            for r in 0..5 {
                worst = worst.max((xi[r] - col[r]).abs() / scale[r]);
            }
        }
        errors.push(worst);
    }
    errors
}

/// Open-loop re-integration of the whole flight from the initial state with the planned
/// controls: the final-state differences [h m, s m, v m/s, θ rad, m kg]. The steep ascent is
/// open-loop unstable, so this drift is a figure, not a check.
pub fn open_loop_drift(tr: &Transcription, traj: &Trajectory, substeps: usize) -> [f64; 5] {
    let p = ModelParams::reference(tr.ocp.factors);
    let mesh = &tr.mesh;
    let mut x = State {
        h: traj.h_m[0],
        s: traj.s_m[0],
        v: traj.v_mps[0],
        theta: traj.theta_rad[0],
        m: traj.m_kg[0],
    };
    for k in 0..mesh.interval_count() {
        let n = mesh.degrees()[k];
        let off = mesh.offset(k);
        let (t_a, t_b) = (traj.t_s[off], traj.t_s[off + n]);
        let ic = IntervalControl::new(tr, traj, k);
        let control = |t: f64| ic.at(t);
        let steps = substeps * n;
        x = sweep(&p, tr, x, &control, t_a, t_b, steps);
    }
    let last = traj.t_s.len() - 1;
    let end = [
        traj.h_m[last],
        traj.s_m[last],
        traj.v_mps[last],
        traj.theta_rad[last],
        traj.m_kg[last],
    ];
    let xi = x.to_array();
    std::array::from_fn(|r| xi[r] - end[r])
}
