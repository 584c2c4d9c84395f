//! Plots like the paper's Figs. 7–8: β truth vs the estimates (with the fused estimate's
//! ±2σ band) above, the road's friction μ̂ (±2 MU_SIGMA, and the true μ where known)
//! under it when the model estimates it, the steering-wheel angle below, as SVG and PNG. plotters lays text out
//! with a TrueType font even for SVG, and we do not bundle one: a system DejaVu Sans
//! (Debian: fonts-dejavu-core) or $SIDESLIP_FONT is used; without one, plots are
//! skipped with a warning.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::trace::{ESTIMATORS, Trace};

/// Fonts tried for PNG text, in order ($SIDESLIP_FONT first).
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Registers a font for the bitmap backend once; false when none is found.
fn font_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| {
        let env = std::env::var("SIDESLIP_FONT").ok();
        for p in env.iter().map(String::as_str).chain(FONT_PATHS) {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

const COLORS: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

/// One plot of `tr` on `root`: β above, the steering-wheel angle below.
fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    tr: &Trace,
    title: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err::<DB>)?;
    let h = root.dim_in_pixel().1 as f64;
    let friction = tr.friction.mu.len() == tr.t.len() && !tr.t.is_empty();
    let (top, rest) = root.split_vertically((h * if friction { 0.5 } else { 0.65 }) as u32);
    let t_start = tr.t.first().copied().unwrap_or(0.0);
    let t_end = tr.t.last().copied().unwrap_or(1.0).max(t_start + 1e-3);
    draw_beta(&top, tr, title, t_start..t_end)?;
    let bottom = if friction {
        let (middle, bottom) = rest.split_vertically((h * 0.25) as u32);
        draw_friction(&middle, tr, t_start..t_end)?;
        bottom
    } else {
        rest
    };
    draw_steering(&bottom, tr, t_start..t_end)?;
    root.present().map_err(err::<DB>)?;
    Ok(())
}

/// A drawing error as text.
fn err<DB: DrawingBackend>(x: DrawingAreaErrorKind<DB::ErrorType>) -> String
where
    DB::ErrorType: 'static,
{
    x.to_string()
}

/// The finite values' range, padded by 10 % (at least 0.1) on each side.
fn padded_range(vs: &[&[f64]]) -> std::ops::Range<f64> {
    let (lo, hi) = vs
        .iter()
        .flat_map(|v| v.iter())
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let pad = ((hi - lo) * 0.1).max(0.1);
    (lo - pad)..(hi + pad)
}

/// (t, v) points of a series of `tr`.
fn points(tr: &Trace, v: &[f64]) -> Vec<(f64, f64)> {
    tr.t.iter()
        .copied()
        .zip(v.iter().copied())
        .collect::<Vec<_>>()
}

/// The upper chart: the truth, the estimates and the fused estimate's ±2σ band, with
/// the legend.
fn draw_beta<DB: DrawingBackend>(
    top: &DrawingArea<DB, Shift>,
    tr: &Trace,
    title: &str,
    t: std::ops::Range<f64>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = err::<DB>;
    let (upper, lower) = two_sigma(&tr.estimates[0], &tr.sigma);
    // The y range follows the truth and the fused estimate's band: a baseline that drifts away is
    // cut at the edge rather than flattening everything else.
    let series: Vec<&[f64]> = vec![&tr.truth, &upper, &lower];
    let yr = padded_range(&series);
    let mut c = ChartBuilder::on(top)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(t, yr.clone())
        .map_err(e)?;
    c.configure_mesh()
        .y_desc("sideslip angle beta (deg)")
        .draw()
        .map_err(e)?;
    let pts = |v: &[f64]| points(tr, v);
    c.draw_series(std::iter::once(band(tr, &upper, &lower)))
        .map_err(e)?
        .label("fused +-2 sigma")
        .legend(band_key);
    c.draw_series(LineSeries::new(pts(&tr.truth), BLACK.stroke_width(2)))
        .map_err(e)?
        .label(tr.reference_label.as_str())
        .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK.stroke_width(2)));
    for k in (0..ESTIMATORS.len()).rev() {
        let color = COLORS[k];
        if tr.estimates[k].iter().all(|v| v.is_nan()) {
            continue; // not run (a baseline without vehicle parameters)
        }
        let clamped: Vec<f64> = tr.estimates[k]
            .iter()
            .map(|v| v.clamp(yr.start, yr.end))
            .collect();
        c.draw_series(LineSeries::new(
            pts(&clamped),
            color.stroke_width(if k <= 1 { 2 } else { 1 }),
        ))
        .map_err(e)?
        .label(ESTIMATORS[k])
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    c.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

/// `v` ± 2`sigma`, upper then lower.
fn two_sigma(v: &[f64], sigma: &[f64]) -> (Vec<f64>, Vec<f64>) {
    v.iter()
        .zip(sigma)
        .map(|(x, s)| (x + 2.0 * s, x - 2.0 * s))
        .unzip()
}

/// The legend's key of a ±2σ band.
fn band_key((x, y): (i32, i32)) -> Rectangle<(i32, i32)> {
    Rectangle::new([(x, y - 4), (x + 16, y + 4)], COLORS[0].mix(0.15).filled())
}

/// The area between `upper` and `lower` over time.
fn band(tr: &Trace, upper: &[f64], lower: &[f64]) -> Polygon<(f64, f64)> {
    let outline: Vec<(f64, f64)> = points(tr, upper)
        .into_iter()
        .chain(points(tr, lower).into_iter().rev())
        .collect();
    Polygon::new(outline, COLORS[0].mix(0.15))
}

/// The middle chart: μ̂ with ±2 MU_SIGMA, and the true μ where the run knows it.
fn draw_friction<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    tr: &Trace,
    t: std::ops::Range<f64>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = err::<DB>;
    let f = &tr.friction;
    let (upper, lower) = two_sigma(&f.mu, &f.sigma);
    let mut c = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(20)
        .y_label_area_size(50)
        // The grid's range, 0.1 … 2.0, and a little room.
        .build_cartesian_2d(t, 0.0..2.1)
        .map_err(e)?;
    c.configure_mesh().y_desc("friction mu").draw().map_err(e)?;
    c.draw_series(std::iter::once(band(tr, &upper, &lower)))
        .map_err(e)?
        .label("mu-hat +-2 sigma")
        .legend(band_key);
    if f.truth.iter().any(|m| m.is_finite()) {
        c.draw_series(LineSeries::new(points(tr, &f.truth), BLACK.stroke_width(2)))
            .map_err(e)?
            .label("true mu")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK.stroke_width(2)));
    }
    let color = COLORS[0];
    c.draw_series(LineSeries::new(points(tr, &f.mu), color.stroke_width(2)))
        .map_err(e)?
        .label("mu-hat")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2)));
    c.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

/// The lower chart: the steering-wheel angle.
fn draw_steering<DB: DrawingBackend>(
    bottom: &DrawingArea<DB, Shift>,
    tr: &Trace,
    t: std::ops::Range<f64>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = err::<DB>;
    let mut s = ChartBuilder::on(bottom)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(t, padded_range(&[&tr.steering_wheel_deg]))
        .map_err(e)?;
    s.configure_mesh()
        .x_desc("time (s)")
        .y_desc("steering wheel (deg)")
        .draw()
        .map_err(e)?;
    s.draw_series(LineSeries::new(
        points(tr, &tr.steering_wheel_deg),
        BLUE.stroke_width(2),
    ))
    .map_err(e)?;
    Ok(())
}

/// Writes `DIR/STEM.svg` and `DIR/STEM.png`; returns the files written (none, with a
/// warning, when no font is found).
pub fn write(dir: &Path, stem: &str, tr: &Trace, title: &str) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", dir.display()))?;
    let csv = dir.join(format!("{stem}.csv"));
    tr.write_csv(&csv)?;
    if !font_ready() {
        static WARNED: OnceLock<()> = OnceLock::new();
        WARNED.get_or_init(|| {
            tracing::warn!("no TrueType font found (install fonts-dejavu-core or set SIDESLIP_FONT=/path/to/font.ttf): plots skipped");
        });
        return Ok(vec![csv]);
    }
    let size = if tr.friction.mu.is_empty() {
        (1000, 700)
    } else {
        (1000, 900)
    };
    let svg = dir.join(format!("{stem}.svg"));
    draw(SVGBackend::new(&svg, size).into_drawing_area(), tr, title)
        .map_err(|e| anyhow::anyhow!("{}: {e}", svg.display()))?;
    let png = dir.join(format!("{stem}.png"));
    draw(
        BitMapBackend::new(&png, size).into_drawing_area(),
        tr,
        title,
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", png.display()))?;
    Ok(vec![svg, png, csv])
}
