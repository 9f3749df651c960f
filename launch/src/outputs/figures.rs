//! Figures as SVG and, beside each, the same drawing as PNG (plotters' SVG and bitmap
//! backends). The PNG's text is drawn with DejaVu Sans embedded in the executable
//! (`assets/fonts/`), so a machine without system fonts draws it too.

use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

// The same plotters drawing code renders both formats, so no SVG rasteriser (resvg, with its
// own font database) is needed; ab_glyph reads the embedded font directly.
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Register the embedded font as plotters' "sans-serif" (once per process). Plotters with
/// `ab_glyph` measures text with it in every backend, so it must precede any drawing.
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            tracing::error!("figures: the embedded font does not parse; text will be missing");
        }
    });
}

/// One panel: a title, the y label, and named series of (x, y).
pub struct Panel<'a> {
    pub title: &'a str,
    pub y_label: &'a str,
    pub series: Vec<(&'a str, Vec<(f64, f64)>)>,
}

/// Panels stacked in a grid of `cols` columns, sharing the x label; written to `path` (SVG)
/// and as PNG beside it.
pub fn write_panels(
    path: &Path,
    x_label: &str,
    panels: &[Panel],
    cols: usize,
) -> anyhow::Result<()> {
    register_font();
    let rows = panels.len().div_ceil(cols);
    let size = (520 * cols as u32, 300 * rows as u32);
    draw_panels(
        SVGBackend::new(path, size).into_drawing_area(),
        path,
        x_label,
        panels,
        cols,
    )?;
    let png = path.with_extension("png");
    draw_panels(
        BitMapBackend::new(&png, size).into_drawing_area(),
        &png,
        x_label,
        panels,
        cols,
    )
}

fn draw_panels<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    path: &Path,
    x_label: &str,
    panels: &[Panel],
    cols: usize,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let rows = panels.len().div_ceil(cols);
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let areas = root.split_evenly((rows, cols));
    let colors = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let pts = panel.series.iter().flat_map(|(_, s)| s.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !(x0.is_finite() && y0.is_finite()) {
            continue;
        }
        let pad = ((y1 - y0) * 0.05).max(1e-9);
        let mut chart = ChartBuilder::on(area)
            .caption(panel.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(panel.y_label)
            .draw()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        for (i, (name, s)) in panel.series.iter().enumerate() {
            let c = colors[i % colors.len()];
            chart
                .draw_series(LineSeries::new(s.iter().copied(), c.stroke_width(2)))
                .map_err(|e| anyhow::anyhow!("{e}"))?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
        }
        if panel.series.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
    }
    root.present()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Figure 6: the solve time of each regeneration on a log axis (one slow solve does not
/// flatten the others), with horizontal marks (name, ms) such as the deadline d, the solve
/// budget and T_r; written to `path` (SVG) and as PNG beside it.
pub fn write_solve_times(
    path: &Path,
    points: &[(f64, f64)],
    marks: &[(String, f64)],
) -> anyhow::Result<()> {
    register_font();
    let size = (640, 360);
    draw_solve_times(
        SVGBackend::new(path, size).into_drawing_area(),
        path,
        points,
        marks,
    )?;
    let png = path.with_extension("png");
    draw_solve_times(
        BitMapBackend::new(&png, size).into_drawing_area(),
        &png,
        points,
        marks,
    )
}

fn draw_solve_times<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    path: &Path,
    points: &[(f64, f64)],
    marks: &[(String, f64)],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let ys = points.iter().map(|p| p.1).chain(marks.iter().map(|m| m.1));
    let (y0, y1) = ys
        .filter(|y| y.is_finite() && *y > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
    let (x0, x1) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    if !(y0.is_finite() && x0.is_finite()) {
        return root
            .present()
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("cannot write {}", path.display()));
    }
    let mut chart = ChartBuilder::on(&root)
        .caption("solve time per regeneration", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        // A decade and more above the highest point or mark holds the legend, so that it
        // never hides a solve.
        .build_cartesian_2d(
            (x0 - 1.0)..(x1 + 1.0),
            ((y0 / 2.0)..(y1 * 25.0)).log_scale(),
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("t_r [s]")
        .y_desc("solve time [ms] (log)")
        .y_label_formatter(&|v| {
            if *v >= 1.0 {
                format!("{v:.0}")
            } else {
                format!("{v}")
            }
        })
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .draw_series(points.iter().map(|p| Circle::new(*p, 3, BLUE.filled())))
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .label("solve")
        .legend(|(x, y)| Circle::new((x + 9, y), 3, BLUE.filled()));
    for (i, (name, ms)) in marks.iter().enumerate() {
        let c = [RED, MAGENTA, GREEN][i % 3];
        chart
            .draw_series(LineSeries::new(
                [(x0 - 1.0, *ms), (x1 + 1.0, *ms)],
                c.stroke_width(1),
            ))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    root.present()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
