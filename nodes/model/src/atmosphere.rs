//! The atmosphere the vehicle model flies in: cubic splines of ln ρ(h) and a(h) through a
//! tabulated atmosphere (by default the U.S. Standard Atmosphere 1976 at 1 km steps,
//! `data/atmosphere_us76.csv`, generated from the standard's defining equations).
//!
//! The exact piecewise standard is in [`crate::us76`]; its temperature profile has kinks at
//! the layer boundaries, which an optimiser that uses second derivatives does not like.
//! The splines here are C² and stay within about 0.2 % of the standard in density and
//! 0.35 m/s in speed of sound (the residual sits at the layer boundaries, where the spline
//! rounds the kinks off); the test `smooth_atmosphere_tracks_us76` measures it.

use crate::error::ModelError;
use crate::spline::Spline1;
use crate::Scalar;
use std::path::Path;

#[derive(Debug, Clone)]
pub struct Atmosphere {
    /// Altitudes of the table [m].
    pub altitude_m: Vec<f64>,
    ln_density: Spline1,
    speed_of_sound: Spline1,
    temperature: Spline1,
    ln_pressure: Spline1,
}

impl Atmosphere {
    /// Density ρ(h) [kg/m³]; h is clamped to the table's range.
    #[inline]
    pub fn density<D: Scalar>(&self, h_m: D) -> D {
        self.ln_density.eval(h_m * 1e-3).exp()
    }

    /// Speed of sound a(h) [m/s]; h is clamped to the table's range.
    #[inline]
    pub fn speed_of_sound<D: Scalar>(&self, h_m: D) -> D {
        self.speed_of_sound.eval(h_m * 1e-3)
    }

    /// Temperature T(h) [K] (for reports; the dynamics do not use it).
    pub fn temperature(&self, h_m: f64) -> f64 {
        self.temperature.eval_f64(h_m * 1e-3)
    }

    /// Pressure p(h) [Pa] (for reports; the dynamics do not use it).
    pub fn pressure(&self, h_m: f64) -> f64 {
        self.ln_pressure.eval_f64(h_m * 1e-3).exp()
    }

    /// Altitude range of the table [m].
    pub fn range_m(&self) -> (f64, f64) {
        (self.altitude_m[0], *self.altitude_m.last().unwrap_or(&0.0))
    }

    /// Parse `h_m,T_K,p_Pa,rho_kg_m3,a_m_s` CSV text.
    pub fn parse(file: &Path, text: &str) -> Result<Self, ModelError> {
        const HEADER: [&str; 5] = ["h_m", "T_K", "p_Pa", "rho_kg_m3", "a_m_s"];
        let err = |line: usize, column: usize, message: String| ModelError::Table {
            file: file.to_path_buf(),
            line,
            column,
            message,
        };
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let mut cols: [Vec<f64>; 5] = Default::default();
        for (index, rec) in reader.records().enumerate() {
            let rec = rec.map_err(|e| err(index + 1, 1, format!("unreadable row: {e}")))?;
            let line = rec
                .position()
                .map(|p| p.line() as usize)
                .unwrap_or(index + 1);
            if index == 0 {
                for (j, want) in HEADER.iter().enumerate() {
                    let got = rec.get(j).unwrap_or("");
                    if got != *want {
                        return Err(err(
                            line,
                            j + 1,
                            format!("header: expected `{want}`, found `{got}`"),
                        ));
                    }
                }
                if rec.len() != HEADER.len() {
                    return Err(err(
                        line,
                        HEADER.len() + 1,
                        format!("header has {} cells, expected 5", rec.len()),
                    ));
                }
                continue;
            }
            if rec.iter().all(|c| c.is_empty()) {
                continue;
            }
            if rec.len() != HEADER.len() {
                let what = if rec.len() < HEADER.len() {
                    "missing"
                } else {
                    "extra"
                };
                return Err(err(
                    line,
                    rec.len().min(5) + 1,
                    format!("{what} cell: row has {} cells, expected 5", rec.len()),
                ));
            }
            for (j, cell) in rec.iter().enumerate() {
                let v: f64 = cell
                    .parse()
                    .map_err(|_| err(line, j + 1, format!("`{cell}` is not a number")))?;
                if !v.is_finite() {
                    return Err(err(line, j + 1, format!("`{cell}` is not finite")));
                }
                if j > 0 && v <= 0.0 {
                    return Err(err(
                        line,
                        j + 1,
                        format!("{} must be positive, found {v}", HEADER[j]),
                    ));
                }
                if j == 0 {
                    if let Some(&prev) = cols[0].last() {
                        if v <= prev {
                            return Err(err(
                                line,
                                1,
                                format!("altitude grid not increasing: {v} after {prev}"),
                            ));
                        }
                    }
                }
                cols[j].push(v);
            }
        }
        if cols[0].len() < 4 {
            return Err(err(
                1,
                1,
                format!("need at least 4 altitude rows, found {}", cols[0].len()),
            ));
        }
        let h_km: Vec<f64> = cols[0].iter().map(|h| h * 1e-3).collect();
        let ln = |v: &[f64]| v.iter().map(|x| x.ln()).collect::<Vec<f64>>();
        let spline = |y: &[f64]| {
            Spline1::new(&h_km, y).map_err(|e| err(1, 1, format!("cannot build the spline: {e}")))
        };
        Ok(Atmosphere {
            ln_density: spline(&ln(&cols[3]))?,
            speed_of_sound: spline(&cols[4])?,
            temperature: spline(&cols[1])?,
            ln_pressure: spline(&ln(&cols[2]))?,
            altitude_m: std::mem::take(&mut cols[0]),
        })
    }
}
