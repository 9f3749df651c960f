//! Loading vehicle data: the default vehicle, a user's folder, and bad files that must fail
//! with an error naming the file, line and column (or key).

use ascent_model::{ModelError, Vehicle};
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data")
}

/// Load the default data with one file's text replaced by `edit(text)`.
fn load_with(file: &str, edit: impl Fn(&str) -> String) -> Result<Vehicle, ModelError> {
    let dir = data_dir();
    let toml_path = dir.join("vehicle.toml");
    let mut toml_text = std::fs::read_to_string(&toml_path).unwrap();
    if file == "vehicle.toml" {
        toml_text = edit(&toml_text);
    }
    Vehicle::from_text(&toml_path, &toml_text, |name| {
        let path = dir.join(name);
        let text = std::fs::read_to_string(&path).map_err(|error| ModelError::Io {
            file: path.clone(),
            error,
        })?;
        Ok((path, if name == file { edit(&text) } else { text }))
    })
}

/// Replace the `col`-th cell (0-based) of line `line` (1-based).
fn set_cell(text: &str, line: usize, col: usize, value: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i + 1 == line {
                let mut cells: Vec<String> = l.split(',').map(String::from).collect();
                cells[col] = value.to_string();
                cells.join(",")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn expect_table_error(
    result: Result<Vehicle, ModelError>,
    file: &str,
    line: usize,
    column: usize,
    needle: &str,
) {
    match result {
        Err(ModelError::Table {
            file: f,
            line: l,
            column: c,
            message,
        }) => {
            let shown = format!("{}:{l}:{c}: {message}", f.display());
            assert!(f.ends_with(file), "wrong file in `{shown}`");
            assert_eq!((l, c), (line, column), "wrong position in `{shown}`");
            assert!(
                message.contains(needle),
                "message `{message}` lacks `{needle}`"
            );
        }
        other => panic!("expected a table error in {file}, got {other:?}"),
    }
}

#[test]
fn default_vehicle_matches_the_shipped_files() {
    let embedded = Vehicle::default_vehicle();
    let loaded = Vehicle::load(&data_dir()).expect("the shipped data loads");
    assert_eq!(embedded.m0, 128_000.0);
    assert_eq!(embedded.cl.values, loaded.cl.values);
    assert_eq!(embedded.isp.column, loaded.isp.column);
    assert_eq!(embedded.ca.mach.len(), 22);
    assert_eq!(embedded.cd.column.len(), 9);
    assert_eq!(embedded.limits, loaded.limits);
    // Table 1: Mach 8 at 45 km, where US76 gives a = 325.82 m/s (T = 264.16 K).
    let vf = embedded.terminal_velocity_mps();
    assert!(
        (vf - 8.0 * 325.82).abs() < 8.0 * 0.02,
        "terminal velocity {vf}"
    );
}

#[test]
fn missing_cell_names_file_line_and_column() {
    let r = load_with("cl.csv", |t| {
        let mut lines: Vec<String> = t.lines().map(String::from).collect();
        let l = &mut lines[4];
        let cut = l.rfind(',').unwrap();
        l.truncate(cut);
        lines.join("\n")
    });
    expect_table_error(r, "cl.csv", 5, 10, "missing cell");
}

#[test]
fn extra_cell_names_file_line_and_column() {
    let r = load_with("cd.csv", |t| {
        let mut lines: Vec<String> = t.lines().map(String::from).collect();
        lines[7].push_str(",0.5");
        lines.join("\n")
    });
    expect_table_error(r, "cd.csv", 8, 11, "extra cell");
}

#[test]
fn nan_cell_names_file_line_and_column() {
    let r = load_with("ca.csv", |t| set_cell(t, 6, 3, "NaN"));
    expect_table_error(r, "ca.csv", 6, 4, "not finite");
    let r = load_with("isp.csv", |t| set_cell(t, 3, 2, "abc"));
    expect_table_error(r, "isp.csv", 3, 3, "not a number");
}

#[test]
fn non_monotone_grids_name_file_line_and_column() {
    // Mach column: Mach 0.9 (line 7) raised above the 0.95 that follows it.
    let r = load_with("cl.csv", |t| set_cell(t, 7, 0, "0.99"));
    expect_table_error(r, "cl.csv", 8, 1, "Mach grid not increasing");
    // Header grid.
    let r = load_with("isp.csv", |t| set_cell(t, 1, 4, "phi=0.4"));
    expect_table_error(r, "isp.csv", 1, 5, "grid not increasing");
    // Atmosphere altitudes.
    let r = load_with("atmosphere_us76.csv", |t| set_cell(t, 12, 0, "9000"));
    expect_table_error(r, "atmosphere_us76.csv", 12, 1, "not increasing");
}

#[test]
fn wrong_headers_are_rejected() {
    let r = load_with("cd.csv", |t| t.replacen("mach,", "Mach,", 1));
    expect_table_error(r, "cd.csv", 1, 1, "must start with `mach`");
    let r = load_with("isp.csv", |t| t.replacen("phi=0.25", "alpha_deg=0.25", 1));
    expect_table_error(r, "isp.csv", 1, 3, "expected `phi`");
    let r = load_with("atmosphere_us76.csv", |t| t.replacen("rho_kg_m3", "rho", 1));
    expect_table_error(r, "atmosphere_us76.csv", 1, 4, "expected `rho_kg_m3`");
}

#[test]
fn scalar_file_errors_name_the_key_and_line() {
    // Unknown key: the TOML parser names it with its line.
    let r = load_with("vehicle.toml", |t| {
        t.replacen("k_s = 0.029", "k_s = 0.029\nk_z = 1.0", 1)
    });
    match r {
        Err(ModelError::Parse { message, .. }) => assert!(
            message.contains("k_z") && message.contains("line"),
            "{message}"
        ),
        other => panic!("expected a parse error, got {other:?}"),
    }
    // Wrong type.
    let r = load_with("vehicle.toml", |t| {
        t.replacen("m0 = 128000.0", "m0 = \"heavy\"", 1)
    });
    assert!(matches!(r, Err(ModelError::Parse { .. })), "{r:?}");
    // Out-of-range limit: alpha_max below alpha_min, reported at its own line.
    let r = load_with("vehicle.toml", |t| {
        t.replacen("alpha_max_deg = 21.0", "alpha_max_deg = -5.0", 1)
    });
    match r {
        Err(ModelError::Config { key, line, .. }) => {
            assert_eq!(key, "limits.alpha_max_deg");
            let text = std::fs::read_to_string(data_dir().join("vehicle.toml")).unwrap();
            assert!(text
                .lines()
                .nth(line - 1)
                .unwrap()
                .starts_with("alpha_max_deg"));
        }
        other => panic!("expected a config error, got {other:?}"),
    }
    // Terminal Mach outside the tables.
    let r = load_with("vehicle.toml", |t| {
        t.replacen("mach_f = 8.0", "mach_f = 14.0", 1)
    });
    assert!(
        matches!(r, Err(ModelError::Config { ref key, .. }) if key == "mission.mach_f"),
        "{r:?}"
    );
    // A file that is not there.
    let r = load_with("vehicle.toml", |t| {
        t.replacen("\"cl.csv\"", "\"nope.csv\"", 1)
    });
    assert!(
        matches!(r, Err(ModelError::Io { ref file, .. }) if file.ends_with("nope.csv")),
        "{r:?}"
    );
}
