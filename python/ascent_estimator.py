"""Model modification and state estimation of section III.B-C.1 (Tang, Li & Zhang 2021),
the same algorithm as nodes/estimator/src/{estimator,eso,rls,fal}.rs:

* RLS (12)-(15) for the scale factors [K_T, K_D, K_L] from the overloads with the
  observation model (10), initialised by batch least squares on the Jacobi-scaled normal
  equations (Cholesky, 1-norm reciprocal condition number >= min_rcond);
* the extended state observer (17) with fal (18), explicit Euler at the sensor period,
  its model being the reference model (16) with the current factors;
* the inertial channel (inertial.rs): h and theta integrated from the measured velocity and
  the accelerometers, corrected by the altimeter at a low bandwidth, and the disturbances
  z4, z5 measured by the accelerometers; it gives the published state unless
  `state = "observer"`;
* the estimator object: advance the observer with the previous frame and command, take in
  frame k (RLS observes (y_k, u_{k-1})), feed the factors once settled (shifting z4, z5 so
  the modelled rates do not jump), coast through missing frames.
"""
import math
from dataclasses import dataclass, field

from ascent_model import Factors


def fal(e, omega, delta):
    """(18): e / delta^(1-omega) for |e| <= delta, sgn(e)|e|^omega otherwise."""
    if abs(e) <= delta:
        return e / math.pow(delta, 1.0 - omega)
    return math.copysign(1.0, e) * math.pow(abs(e), omega)


@dataclass
class Settings:
    beta: tuple = (5.0, 5.0, 5.0, 5.0, 100.0, 100.0)
    omega_v: float = 0.5
    omega_theta: float = 0.5
    delta0: float = 0.2
    forgetting: float = 1.0
    model_modification: bool = True
    step_s: float = 0.01
    theta_max_rad: float = 88.0 * math.pi / 180.0
    v_min_mps: float = 1.0
    min_batch_frames: int = 2
    min_rcond: float = 1e-10
    initial_path_angle_rad: float = 0.0
    settle_frames: int = 50
    state: str = "inertial"
    inertial: dict = field(default_factory=lambda: dict(INERTIAL_DEFAULTS))

    CONFIG_KEYS = ("beta", "omega_v", "omega_theta", "delta0", "forgetting",
                   "model_modification", "step_s", "state", "inertial")

    @classmethod
    def from_config(cls, cfg):
        """From the TOML of EstimatorConfig (node.rs): unknown keys are an error, as there."""
        unknown = set(cfg) - set(cls.CONFIG_KEYS)
        if unknown:
            raise ValueError(f"unknown estimator config keys: {sorted(unknown)}")
        s = cls(**{k: cfg[k] for k in cls.CONFIG_KEYS if k in cfg})
        s.beta = tuple(float(b) for b in s.beta)
        unknown = set(s.inertial) - set(INERTIAL_DEFAULTS)
        if unknown:
            raise ValueError(f"unknown estimator.inertial config keys: {sorted(unknown)}")
        s.inertial = {**INERTIAL_DEFAULTS, **s.inertial}
        s.validate()
        return s

    def validate(self):
        if len(self.beta) != 6 or not all(math.isfinite(b) and b >= 0 for b in self.beta):
            raise ValueError(f"eso.beta: six finite values >= 0 expected, found {self.beta}")
        for k in ("omega_v", "omega_theta"):
            w = getattr(self, k)
            if not (0 < w <= 1):
                raise ValueError(f"eso.{k}: must be in (0, 1], found {w}")
        for k in ("delta0", "step_s", "v_min_mps"):
            x = getattr(self, k)
            if not (math.isfinite(x) and x > 0):
                raise ValueError(f"eso.{k}: must be a positive number, found {x}")
        if not (0 < self.forgetting <= 1):
            raise ValueError(f"rls.forgetting: must be in (0, 1], found {self.forgetting}")
        if self.state not in ("inertial", "observer"):
            raise ValueError(f"state: `inertial` or `observer`, found {self.state!r}")
        for k in ("omega_rad_s", "zeta", "disturbance_tau_s"):
            x = self.inertial[k]
            if not (math.isfinite(x) and x > 0):
                raise ValueError(f"inertial.{k}: must be a positive number, found {x}")


INERTIAL_DEFAULTS = dict(omega_rad_s=0.25, zeta=0.8, measured_disturbances=True,
                         disturbance_tau_s=0.1)


@dataclass
class Measurement:
    altitude_m: float
    velocity_mps: float
    mass_kg: float
    range_m: float
    overload_x: float
    overload_y: float

    def is_finite(self):
        return all(math.isfinite(x) for x in (self.altitude_m, self.velocity_mps, self.mass_kg,
                                              self.range_m, self.overload_x, self.overload_y))


def _inverse_spd(a):
    """Inverse of a symmetric PSD 3x3 by Cholesky of its Jacobi scaling; (inverse, rcond)."""
    d = [a[i][i] for i in range(3)]
    if not all(math.isfinite(x) and x > 0 for x in d):
        return None
    s = [1.0 / math.sqrt(x) for x in d]
    b = [[a[i][j] * s[i] * s[j] for j in range(3)] for i in range(3)]
    l = [[0.0] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(i + 1):
            acc = 0.0
            for k in range(j):
                acc += l[i][k] * l[j][k]
            if i == j:
                piv = b[i][i] - acc
                if not piv > 0:
                    return None
                l[i][i] = math.sqrt(piv)
            else:
                l[i][j] = (b[i][j] - acc) / l[j][j]
    binv = [[0.0] * 3 for _ in range(3)]
    for c in range(3):
        z = [0.0] * 3
        for i in range(3):
            acc = 0.0
            for k in range(i):
                acc += l[i][k] * z[k]
            z[i] = ((1.0 if i == c else 0.0) - acc) / l[i][i]
        x = [0.0] * 3
        for i in (2, 1, 0):
            acc = 0.0
            for k in range(i + 1, 3):
                acc += l[k][i] * x[k]
            x[i] = (z[i] - acc) / l[i][i]
        for i in range(3):
            binv[i][c] = x[i]

    def norm1(m):
        return max(abs(m[0][j]) + abs(m[1][j]) + abs(m[2][j]) for j in range(3))

    rcond = 1.0 / (norm1(b) * norm1(binv))
    inv = [[binv[i][j] * s[i] * s[j] for j in range(3)] for i in range(3)]
    return inv, rcond


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class Rls:
    def __init__(self, settings):
        self.s = settings
        self.theta = [1.0, 1.0, 1.0]
        self.p = [[0.0] * 3 for _ in range(3)]
        self.hth = [[0.0] * 3 for _ in range(3)]
        self.hty = [0.0] * 3
        self.frames = 0
        self.initialised = False

    def factors(self):
        return Factors(self.theta[0], self.theta[1], self.theta[2])

    def observe(self, veh, y, throttle, alpha):
        """One frame; returns 'collecting', 'initialised', 'updated' or 'rejected'."""
        if (not y.is_finite() or not math.isfinite(throttle) or not math.isfinite(alpha)
                or y.velocity_mps <= 0 or y.mass_kg <= 0):
            return "rejected"
        # Observation matrix H of (10): standard-model forces at the measured h, v, m.
        f = veh.forces(Factors(), y.altitude_m, y.velocity_mps, throttle, alpha)
        w = y.mass_kg * veh.g0
        sa, ca = math.sin(alpha), math.cos(alpha)
        h = [[f["thrust"] / w, -f["drag"] * ca / w, f["lift"] * sa / w],
             [0.0, f["drag"] * sa / w, f["lift"] * ca / w]]
        return self.update(h, [y.overload_x, y.overload_y])

    def update(self, h, y):
        if not all(math.isfinite(x) for x in h[0] + h[1] + y):
            return "rejected"
        if not self.initialised:
            return self._accumulate(h, y)
        lam = self.s.forgetting
        p = self.p
        pht = [[_dot3(p[i], h[r]) for r in range(2)] for i in range(3)]
        s = [[h[a][0] * pht[0][b] + h[a][1] * pht[1][b] + h[a][2] * pht[2][b]
              + (lam if a == b else 0.0) for b in range(2)] for a in range(2)]
        det = s[0][0] * s[1][1] - s[0][1] * s[1][0]
        if not (math.isfinite(det) and det > 0):
            return "rejected"
        si = [[s[1][1] / det, -s[0][1] / det], [-s[1][0] / det, s[0][0] / det]]
        k = [[pht[i][0] * si[0][b] + pht[i][1] * si[1][b] for b in range(2)] for i in range(3)]
        resid = [y[0] - _dot3(h[0], self.theta), y[1] - _dot3(h[1], self.theta)]
        theta = [self.theta[i] + (k[i][0] * resid[0] + k[i][1] * resid[1]) for i in range(3)]
        pn = [[(p[i][j] - k[i][0] * pht[j][0] - k[i][1] * pht[j][1]) / lam for j in range(3)]
              for i in range(3)]
        for i in range(3):
            for j in range(i):
                m = 0.5 * (pn[i][j] + pn[j][i])
                pn[i][j] = m
                pn[j][i] = m
        if not all(math.isfinite(x) for x in theta + pn[0] + pn[1] + pn[2]):
            return "rejected"
        self.theta, self.p = theta, pn
        self.frames += 1
        return "updated"

    def _accumulate(self, h, y):
        for row in range(2):
            for i in range(3):
                self.hty[i] += h[row][i] * y[row]
                for j in range(3):
                    self.hth[i][j] += h[row][i] * h[row][j]
        self.frames += 1
        if self.frames < self.s.min_batch_frames:
            return "collecting"
        r = _inverse_spd(self.hth)
        if r is None or r[1] < self.s.min_rcond:
            return "collecting"
        inv, _ = r
        theta = [_dot3(inv[i], self.hty) for i in range(3)]
        if not all(math.isfinite(x) for x in theta):
            return "collecting"
        self.theta, self.p, self.initialised = theta, inv, True
        return "initialised"


class Eso:
    """The observer (17); z = [h, v, theta, dist_v, dist_theta]."""

    def __init__(self, settings, z0, factors):
        self.s = settings
        self.z = list(z0)
        self.factors = factors
        self.last = None  # (throttle, alpha, mass) of the last step

    def _model(self, veh, factors, m, throttle, alpha, aero=None):
        v = max(self.z[1], self.s.v_min_mps)
        return veh.accelerations(factors, self.z[0], v, self.z[2], m, throttle, alpha, aero)

    def step(self, veh, y, throttle, alpha):
        """One Euler step with measurement y and command u; returns 'updated', 'guarded', 'rejected'."""
        if not y.is_finite() or not math.isfinite(throttle) or not math.isfinite(alpha) or y.mass_kg <= 0:
            return "rejected"
        s = self.s
        b = s.beta
        z1, z2, z3, z4, z5 = self.z
        velocity_clamped = z2 < s.v_min_mps
        zv = max(z2, s.v_min_mps)
        e1 = z1 - y.altitude_m
        e2 = z2 - y.velocity_mps
        sin3, cos3 = math.sin(z3), math.cos(z3)
        e3 = (b[0] * e1 - e2 * sin3) / (zv * cos3)
        fv, ft = self._model(veh, self.factors, y.mass_kg, throttle, alpha)
        dz = (z2 * sin3 - b[1] * e1 - e2 * sin3,
              fv + z4 - b[2] * e2,
              ft + z5 / zv - b[3] * e3,
              -b[4] * fal(e2, s.omega_v, s.delta0),
              -b[5] * fal(e3, s.omega_theta, s.delta0))
        z = [self.z[i] + s.step_s * dz[i] for i in range(5)]
        theta_clamped = abs(z[2]) > s.theta_max_rad
        z[2] = min(max(z[2], -s.theta_max_rad), s.theta_max_rad)
        if not all(math.isfinite(x) for x in z):
            return "rejected"
        self.z = z
        self.last = (throttle, alpha, y.mass_kg)
        return "guarded" if (theta_clamped or velocity_clamped) else "updated"

    def coast(self, veh, m, throttle, alpha):
        if not (m > 0 and math.isfinite(throttle) and math.isfinite(alpha)):
            return "rejected"
        s = self.s
        zv = max(self.z[1], s.v_min_mps)
        fv, ft = self._model(veh, self.factors, m, throttle, alpha)
        z = list(self.z)
        z[0] += s.step_s * self.z[1] * math.sin(self.z[2])
        z[1] += s.step_s * (fv + self.z[3])
        z[2] = min(max(z[2] + s.step_s * (ft + self.z[4] / zv), -s.theta_max_rad), s.theta_max_rad)
        if not all(math.isfinite(x) for x in z):
            return "rejected"
        self.z = z
        self.last = (throttle, alpha, m)
        return "updated"

    def set_factors(self, veh, factors):
        if not all(math.isfinite(x) for x in (factors.thrust, factors.drag, factors.lift)):
            return False
        if self.last is not None:
            throttle, alpha, m = self.last
            v = max(self.z[1], self.s.v_min_mps)
            aero = veh.aero(self.z[0], v, throttle, alpha)  # the same tables for both factor sets
            fv0, ft0 = self._model(veh, self.factors, m, throttle, alpha, aero)
            fv1, ft1 = self._model(veh, factors, m, throttle, alpha, aero)
            self.z[3] -= fv1 - fv0
            self.z[4] -= (ft1 - ft0) * max(self.z[1], self.s.v_min_mps)
        self.factors = factors
        return True


class Inertial:
    """The inertial channel (inertial.rs): h, theta and the measured disturbances."""

    def __init__(self, settings, y, theta_rad):
        c = settings.inertial
        self.s = settings
        self.k1 = 2.0 * c["zeta"] * c["omega_rad_s"]
        self.k2 = c["omega_rad_s"] * c["omega_rad_s"]
        self.tau = c["disturbance_tau_s"] if c["measured_disturbances"] else None
        self.h, self.theta = y.altitude_m, theta_rad
        self.last = None  # (a_theta measured, (throttle, alpha)) of the last step
        self.dist = None

    def step(self, veh, factors, prev, now, newest, v_mps, u):
        """t_{k-1} -> t_k under u = (throttle, alpha), by the trapezoid rule: theta with the
        mean path-normal specific force of the step's ends (the start's measured under
        u_{k-2}, plus the model's change to u_{k-1}), h with the mean velocity and path
        angle; then the disturbances at t_k."""
        throttle, alpha = u
        m = newest.mass_kg

        def a_model(h, v, throttle, alpha):
            F = veh.forces(factors, h, v, throttle, alpha)
            sin_a, cos_a = math.sin(alpha), math.cos(alpha)
            return ((F["thrust"] * cos_a - F["drag"]) / m,
                    (F["thrust"] * sin_a + F["lift"]) / m)

        vmin = self.s.v_min_mps
        v0 = max(prev.velocity_mps if prev is not None else v_mps, vmin)
        v1 = max(now.velocity_mps if now is not None else v0, vmin)
        v = 0.5 * (v0 + v1)
        sin_a, cos_a = math.sin(alpha), math.cos(alpha)
        nx, ny = newest.overload_x, newest.overload_y
        measured = (veh.g0 * (nx * cos_a - ny * sin_a), veh.g0 * (nx * sin_a + ny * cos_a))
        if self.last is None:
            a_start = measured[1]
        else:
            a, u_last = self.last
            a_start = a
            if u_last != u:
                a_start += a_model(self.h, v0, *u)[1] - a_model(self.h, v0, *u_last)[1]
        a_theta = 0.5 * (a_start + measured[1])
        e = self.h - prev.altitude_m if prev is not None else 0.0
        cos_t = math.cos(self.theta)
        r = self.h + veh.earth_radius
        g = veh.g0 * (veh.earth_radius / r) ** 2
        dtheta = a_theta / v - (g / v - v / r) * cos_t - self.k2 * e / (v * cos_t)
        tmax = self.s.theta_max_rad
        theta = min(max(self.theta + self.s.step_s * dtheta, -tmax), tmax)
        h = self.h + self.s.step_s * (v * math.sin(0.5 * (self.theta + theta)) - self.k1 * e)
        if not all(math.isfinite(x) for x in (h, theta, *measured)):
            return
        self.h, self.theta = h, theta
        self.last = (measured[1], u)
        if self.tau is not None:
            av, at = a_model(h, v1, throttle, alpha)
            d = (measured[0] - av, measured[1] - at)
            gain = min(self.s.step_s / self.tau, 1.0)
            if self.dist is None:
                self.dist = d
            else:
                self.dist = tuple(x + gain * (y - x) for x, y in zip(self.dist, d))


@dataclass
class Output:
    z: list
    range_m: float
    mass_kg: float
    factors: Factors
    converged: bool
    rls_frames: int
    health: str  # 'ok' or 'coasting'
    missed: int
    guarded: bool


class Estimator:
    def __init__(self, settings):
        settings.validate()
        self.s = settings
        self.eso = None
        self.inertial = None
        self.rls = Rls(settings)
        self.pending = None
        self.last_valid = None
        self.missed = 0
        self.converged = False
        self.guarded = False

    def update(self, veh, y, u_prev):
        """Frame k: y the measurement (None if missing), u_prev = (throttle, alpha) held over
        [t_{k-1}, t_k] (None at k = 0). The output at t_k, or None before a valid frame."""
        if y is not None and not (y.is_finite() and y.mass_kg > 0 and y.velocity_mps > 0):
            y = None
        # 1. Advance the observer to t_k.
        if self.eso is not None and u_prev is not None:
            prev, self.pending = self.pending, None
            if prev is not None:
                self.guarded = self.eso.step(veh, prev, *u_prev) == "guarded"
            else:
                m = self.last_valid.mass_kg if self.last_valid is not None else 1.0
                self.eso.coast(veh, m, *u_prev)
            newest = y if y is not None else self.last_valid
            if self.inertial is not None and newest is not None:
                self.inertial.step(veh, self.eso.factors, prev, y, newest, self.eso.z[1],
                                   tuple(u_prev))
        # 2. Take in frame k.
        if y is not None:
            self.missed = 0
            if self.eso is None:
                z0 = (y.altitude_m, y.velocity_mps, self.s.initial_path_angle_rad, 0.0, 0.0)
                self.eso = Eso(self.s, z0, Factors())
                if self.s.state == "inertial":
                    self.inertial = Inertial(self.s, y, self.s.initial_path_angle_rad)
            if self.s.model_modification and u_prev is not None:
                if self.rls.observe(veh, y, *u_prev) in ("updated", "initialised"):
                    self._feed_factors(veh)
            self.pending = y
            self.last_valid = y
        else:
            self.missed += 1
            self.pending = None
        if self.eso is None or self.last_valid is None:
            return None
        z = list(self.eso.z)
        if self.inertial is not None:
            z[0], z[2] = self.inertial.h, self.inertial.theta
            if self.inertial.dist is not None:
                z[3], z[4] = self.inertial.dist
        return Output(z, self.last_valid.range_m, self.last_valid.mass_kg,
                      self.eso.factors, self.converged, self.rls.frames,
                      "coasting" if self.missed > 0 else "ok", self.missed, self.guarded)

    def _feed_factors(self, veh):
        if not self.rls.initialised:
            return
        if not self.converged:
            after_init = max(self.rls.frames - self.s.min_batch_frames, 0)
            if after_init < self.s.settle_frames:
                return
            self.converged = True
        self.eso.set_factors(veh, self.rls.factors())
