"""The vehicle physics the estimator needs: forces (2)(3) and equations of motion (1)/(16),
from the vehicle data in nodes/model/data (vehicle.toml and the CSV tables).

Interpolation as in nodes/model/src/spline.rs: not-a-knot cubic splines (every axis here
has at least 4 knots), inputs clamped to the knot range —
* atmosphere: ln rho(h_km) and a(h_km), scipy CubicSpline(bc_type='not-a-knot');
* C_L, C_D, C_A over (Mach, alpha_deg) and Isp over (Mach, phi): tensor-product splines,
  scipy RectBivariateSpline(kx=3, ky=3, s=0), whose interpolating knots (the grid without
  its second and next-to-last points) are exactly those of the not-a-knot spline.
"""
import bisect
import csv
import math
import os
import tomllib
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, RectBivariateSpline

RAD_TO_DEG = 180.0 / math.pi
DEFAULT_VEHICLE_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "nodes", "model", "data")


class Spline1:
    """Not-a-knot cubic spline through (x, y), clamped outside [x0, xn]."""

    def __init__(self, x, y):
        if len(x) < 4:
            raise ValueError("Spline1 needs at least 4 knots (not-a-knot)")
        cs = CubicSpline(np.asarray(x, float), np.asarray(y, float), bc_type="not-a-knot")
        self.knots = [float(v) for v in cs.x]
        # Piecewise polynomial of scipy: c[k][i] multiplies (x - x_i)^(3-k).
        self.coef = [tuple(float(cs.c[k, i]) for k in range(4)) for i in range(len(x) - 1)]
        self.lo, self.hi = self.knots[0], self.knots[-1]

    def __call__(self, x):
        x = min(max(x, self.lo), self.hi)
        i = min(max(bisect.bisect_right(self.knots, x) - 1, 0), len(self.coef) - 1)
        c3, c2, c1, c0 = self.coef[i]
        d = x - self.knots[i]
        return ((c3 * d + c2) * d + c1) * d + c0


class Spline2:
    """Tensor-product not-a-knot bicubic spline on a grid, clamped per axis."""

    def __init__(self, x, y, z):
        if len(x) < 4 or len(y) < 4:
            raise ValueError("Spline2 needs at least 4 knots per axis (not-a-knot)")
        self.s = RectBivariateSpline(np.asarray(x, float), np.asarray(y, float),
                                     np.asarray(z, float), kx=3, ky=3, s=0)
        self.xlo, self.xhi = float(x[0]), float(x[-1])
        self.ylo, self.yhi = float(y[0]), float(y[-1])

    def __call__(self, x, y):
        x = min(max(x, self.xlo), self.xhi)
        y = min(max(y, self.ylo), self.yhi)
        return float(self.s.ev(x, y))


def _read_table(path, column_variable):
    with open(path, newline="") as f:
        rows = [[c.strip() for c in r] for r in csv.reader(f) if any(c.strip() for c in r)]
    head = rows[0]
    if head[0] != "mach":
        raise ValueError(f"{path}: header must start with `mach`")
    cols = []
    for cell in head[1:]:
        var, val = cell.split("=", 1)
        if var != column_variable:
            raise ValueError(f"{path}: header variable `{var}`, expected `{column_variable}`")
        cols.append(float(val))
    mach = [float(r[0]) for r in rows[1:]]
    vals = [[float(c) for c in r[1:]] for r in rows[1:]]
    return Spline2(mach, cols, vals)


class Atmosphere:
    def __init__(self, path):
        with open(path, newline="") as f:
            rows = [[c.strip() for c in r] for r in csv.reader(f) if any(c.strip() for c in r)]
        if rows[0] != ["h_m", "T_K", "p_Pa", "rho_kg_m3", "a_m_s"]:
            raise ValueError(f"{path}: unexpected header {rows[0]}")
        data = [[float(c) for c in r] for r in rows[1:]]
        h_km = [r[0] * 1e-3 for r in data]
        self.ln_density = Spline1(h_km, [math.log(r[3]) for r in data])
        self.sound = Spline1(h_km, [r[4] for r in data])

    def density(self, h_m):
        return math.exp(self.ln_density(h_m * 1e-3))

    def speed_of_sound(self, h_m):
        return self.sound(h_m * 1e-3)


@dataclass
class Factors:
    thrust: float = 1.0
    drag: float = 1.0
    lift: float = 1.0


NOMINAL = Factors()


class Vehicle:
    """vehicle.toml and its tables (a folder holding vehicle.toml, or the TOML's path)."""

    def __init__(self, path=None):
        path = path or DEFAULT_VEHICLE_DIR
        toml_path = os.path.join(path, "vehicle.toml") if os.path.isdir(path) else path
        folder = os.path.dirname(os.path.abspath(toml_path))
        with open(toml_path, "rb") as f:
            t = tomllib.load(f)
        v, e, tb = t["vehicle"], t["environment"], t["tables"]
        self.m0, self.s_ref, self.s_c, self.k_s = v["m0"], v["s_ref"], v["s_c"], v["k_s"]
        self.earth_radius, self.g0 = e["earth_radius"], e["g0"]
        self.atmosphere = Atmosphere(os.path.join(folder, e["atmosphere"]))
        self.cl = _read_table(os.path.join(folder, tb["cl"]), "alpha_deg")
        self.cd = _read_table(os.path.join(folder, tb["cd"]), "alpha_deg")
        self.ca = _read_table(os.path.join(folder, tb["ca"]), "alpha_deg")
        self.isp = _read_table(os.path.join(folder, tb["isp"]), "phi")

    def aero(self, h, v, throttle, alpha):
        """Factor-free quantities at (h, v, u): (rho, a, mach, q, cl, cd, ca, isp, gravity)."""
        rho = self.atmosphere.density(h)
        a = self.atmosphere.speed_of_sound(h)
        mach = v / a
        alpha_deg = alpha * RAD_TO_DEG
        cl = self.cl(mach, alpha_deg)
        cd = self.cd(mach, alpha_deg)
        ca = self.ca(mach, alpha_deg)
        isp = self.isp(mach, throttle)
        q = rho * v * v * 0.5
        r = (1.0 / (h + self.earth_radius)) * self.earth_radius
        return rho, a, mach, q, cl, cd, ca, isp, r * r * self.g0

    def forces(self, f, h, v, throttle, alpha, aero=None):
        """(16)'s forces with scale factors f: dict of every quantity (`ascent vehicle` names)."""
        rho, a, mach, q, cl, cd, ca, isp, g = aero or self.aero(h, v, throttle, alpha)
        lift = q * cl * (self.s_ref * f.lift)
        drag = q * cd * (self.s_ref * f.drag)
        fuel_flow = throttle * rho * v * ca * (self.k_s * self.s_c)
        thrust = fuel_flow * isp * (self.g0 * f.thrust)
        return dict(rho=rho, speed_of_sound=a, mach=mach, q=q, cl=cl, cd=cd, ca=ca, isp=isp,
                    lift=lift, drag=drag, thrust=thrust, fuel_flow=fuel_flow, gravity=g)

    def accelerations(self, f, h, v, theta, m, throttle, alpha, aero=None):
        """dv/dt [m/s^2] and dtheta/dt [rad/s] of (1)/(16)."""
        F = self.forces(f, h, v, throttle, alpha, aero)
        sin_t, cos_t = math.sin(theta), math.cos(theta)
        sin_a, cos_a = math.sin(alpha), math.cos(alpha)
        radius = h + self.earth_radius
        g = F["gravity"]
        vdot = (F["thrust"] * cos_a - F["drag"]) / m - g * sin_t
        tdot = (F["thrust"] * sin_a + F["lift"]) / (m * v) - (g / v - v / radius) * cos_t
        return vdot, tdot

    def derivatives(self, f, h, s, v, theta, m, throttle, alpha):
        """(1)/(16): dh, ds, dv, dtheta, dm."""
        F = self.forces(f, h, v, throttle, alpha)
        vdot, tdot = self.accelerations(f, h, v, theta, m, throttle, alpha)
        radius = h + self.earth_radius
        return (v * math.sin(theta), v * math.cos(theta) * self.earth_radius / radius,
                vdot, tdot, -F["fuel_flow"])
