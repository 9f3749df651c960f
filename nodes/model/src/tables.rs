//! The vehicle's coefficient tables (C_L, C_D, C_A over Mach × α; Isp over Mach × φ) and
//! their C²-smooth interpolation.
//!
//! File layout (see `data/README.md`): the header row is `mach,<name>=<value>,...` giving
//! the second grid; every further row is a Mach value followed by one cell per column.

use crate::error::ModelError;
use crate::spline::Spline2;
use crate::Scalar;
use std::path::{Path, PathBuf};

/// One coefficient table with its spline.
#[derive(Debug, Clone)]
pub struct Table2 {
    /// What the table holds (for messages), e.g. "cl".
    pub name: String,
    /// Name of the second grid variable as written in the header, e.g. "alpha_deg" or "phi".
    pub column_variable: String,
    pub mach: Vec<f64>,
    pub column: Vec<f64>,
    /// values[i][j] at (mach[i], column[j]).
    pub values: Vec<Vec<f64>>,
    spline: Spline2,
}

impl Table2 {
    /// Interpolated value; Mach and the column variable are clamped to the grid.
    #[inline]
    pub fn eval<D: Scalar>(&self, mach: D, col: D) -> D {
        self.spline.eval(mach, col)
    }

    /// Parse a table from CSV text. `file` names it in errors; `column_variable` is the
    /// header's expected second grid name ("alpha_deg" or "phi").
    pub fn parse(
        name: &str,
        file: &Path,
        text: &str,
        column_variable: &str,
    ) -> Result<Self, ModelError> {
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
        let mut records = reader.records();
        let header = match records.next() {
            Some(Ok(r)) => r,
            Some(Err(e)) => return Err(err(1, 1, format!("unreadable header: {e}"))),
            None => return Err(err(1, 1, "empty file: expected a header row".into())),
        };
        if header.get(0) != Some("mach") {
            return Err(err(
                1,
                1,
                format!(
                    "header must start with `mach`, found `{}`",
                    header.get(0).unwrap_or("")
                ),
            ));
        }
        let mut column = Vec::new();
        for (j, cell) in header.iter().enumerate().skip(1) {
            let Some((var, value)) = cell.split_once('=') else {
                return Err(err(
                    1,
                    j + 1,
                    format!("header cell `{cell}` is not `{column_variable}=<value>`"),
                ));
            };
            if var != column_variable {
                return Err(err(
                    1,
                    j + 1,
                    format!("header variable `{var}`, expected `{column_variable}`"),
                ));
            }
            let v: f64 = value
                .parse()
                .map_err(|_| err(1, j + 1, format!("header value `{value}` is not a number")))?;
            if !v.is_finite() {
                return Err(err(
                    1,
                    j + 1,
                    format!("header value `{value}` is not finite"),
                ));
            }
            if let Some(&prev) = column.last() {
                if v <= prev {
                    return Err(err(
                        1,
                        j + 1,
                        format!("{column_variable} grid not increasing: {v} after {prev}"),
                    ));
                }
            }
            column.push(v);
        }
        if column.len() < 2 {
            return Err(err(
                1,
                1,
                format!(
                    "need at least two `{column_variable}` columns, found {}",
                    column.len()
                ),
            ));
        }
        let mut mach = Vec::new();
        let mut values = Vec::new();
        for rec in records {
            let rec = rec.map_err(|e| {
                let line = e.position().map(|p| p.line() as usize).unwrap_or(0);
                err(line, 1, format!("unreadable row: {e}"))
            })?;
            let line = rec.position().map(|p| p.line() as usize).unwrap_or(0);
            if rec.iter().all(|c| c.is_empty()) {
                continue;
            }
            if rec.len() != column.len() + 1 {
                let col = rec.len().min(column.len() + 1) + 1;
                let what = if rec.len() < column.len() + 1 {
                    "missing"
                } else {
                    "extra"
                };
                return Err(err(
                    line,
                    col,
                    format!(
                        "{what} cell: row has {} cells, header has {}",
                        rec.len(),
                        column.len() + 1
                    ),
                ));
            }
            let mut row = Vec::with_capacity(column.len());
            for (j, cell) in rec.iter().enumerate() {
                let v: f64 = cell
                    .parse()
                    .map_err(|_| err(line, j + 1, format!("`{cell}` is not a number")))?;
                if !v.is_finite() {
                    return Err(err(line, j + 1, format!("`{cell}` is not finite")));
                }
                if j == 0 {
                    if let Some(&prev) = mach.last() {
                        if v <= prev {
                            return Err(err(
                                line,
                                1,
                                format!("Mach grid not increasing: {v} after {prev}"),
                            ));
                        }
                    }
                    mach.push(v);
                } else {
                    row.push(v);
                }
            }
            values.push(row);
        }
        if mach.len() < 2 {
            return Err(err(
                1,
                1,
                format!("need at least two Mach rows, found {}", mach.len()),
            ));
        }
        let spline = Spline2::new(&mach, &column, &values)
            .map_err(|e| err(1, 1, format!("cannot build the spline: {e}")))?;
        Ok(Table2 {
            name: name.to_string(),
            column_variable: column_variable.to_string(),
            mach,
            column,
            values,
            spline,
        })
    }

    /// Read and parse a table file.
    pub fn load(name: &str, file: &Path, column_variable: &str) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(file).map_err(|error| ModelError::Io {
            file: PathBuf::from(file),
            error,
        })?;
        Self::parse(name, file, &text, column_variable)
    }
}
