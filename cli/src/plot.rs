//! Log-log error plots (plotters, PNG): relative RMSE against time and against spp, one
//! line per configuration. Text uses DejaVu Sans when installed (Debian's
//! `fonts-dejavu-core`); without a font the plot is drawn without labels.

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;

const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers a font with plotters once; false when none is installed.
fn font_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        for p in FONT_PATHS {
            if let Ok(bytes) = std::fs::read(p) {
                // plotters keeps fonts for the life of the program.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

/// The plotted points by label: (spp, seconds, relative RMSE), positive ones only.
type Series = BTreeMap<String, Vec<(f64, f64, f64)>>;

fn collect_series<T>(rows: &[T], get: impl Fn(&T) -> (String, f64, f64, f64)) -> Series {
    let mut series = Series::new();
    for r in rows {
        let (label, spp, secs, relmse) = get(r);
        if relmse > 0.0 && secs > 0.0 && spp > 0.0 {
            series
                .entry(label)
                .or_default()
                .push((spp, secs, relmse.sqrt()));
        }
    }
    series
}

/// Draws `plot.png`: for each configuration (label), rel-RMSE = sqrt(relMSE) against
/// seconds (left) and spp (right).
pub fn error_plot<T>(
    path: &Path,
    rows: &[T],
    get: impl Fn(&T) -> (String, f64, f64, f64),
) -> Result<()> {
    let series = collect_series(rows, get);
    let all: Vec<&(f64, f64, f64)> = series.values().flatten().collect();
    if all.is_empty() {
        return Err(anyhow!("nothing to plot"));
    }
    let range = |f: fn(&(f64, f64, f64)) -> f64| {
        let lo = all.iter().map(|p| f(p)).fold(f64::INFINITY, f64::min);
        let hi = all.iter().map(|p| f(p)).fold(0.0, f64::max);
        (lo * 0.8)..(hi * 1.25)
    };
    let text = font_available();
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(600);
    for (area, by_time) in [(left, true), (right, false)] {
        let x_range = if by_time {
            range(|p| p.1)
        } else {
            range(|p| p.0)
        };
        let mut b = ChartBuilder::on(&area);
        b.margin(15);
        if text {
            b.caption(
                if by_time {
                    "rel. RMSE vs time (s)"
                } else {
                    "rel. RMSE vs spp"
                },
                ("sans-serif", 20),
            )
            .x_label_area_size(35)
            .y_label_area_size(55);
        }
        let mut chart = b.build_cartesian_2d(x_range.log_scale(), range(|p| p.2).log_scale())?;
        if text {
            chart
                .configure_mesh()
                .label_style(("sans-serif", 13))
                .draw()?;
        } else {
            chart
                .configure_mesh()
                .disable_x_mesh()
                .disable_y_mesh()
                .draw()?;
        }
        for (i, (label, pts)) in series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let xy: Vec<(f64, f64)> = pts
                .iter()
                .map(|p| (if by_time { p.1 } else { p.0 }, p.2))
                .collect();
            chart.draw_series(xy.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
            let s = chart.draw_series(LineSeries::new(xy, color.stroke_width(2)))?;
            if text {
                s.label(label.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()?;
        }
    }
    root.present()?;
    Ok(())
}
