//! The picture of a singularity map (plotters, PNG by the png crate): a heat map of
//! log10 |det(K N_sa)| or σ_min over the two swept joints with a colour bar, the P6R's
//! closed-form singular curves (Eq. 31) with a legend, and optionally a run's path.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use thiserror::Error;

use crate::davies::p6r::Family;
use crate::sweep::Map;
use crate::sweep::curves::Curve;

/// The font every label is drawn in (DejaVu Sans, vendored with its licence).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const SANS: &str = "sans-serif";

/// Which value the heat map shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Value {
    /// log10 |det(K N_sa)| (0 shown at the floor of the scale).
    #[default]
    LogDet,
    /// σ_min(K N_sa).
    SigmaMin,
}

impl Value {
    /// The colour bar's label.
    pub fn label(self) -> &'static str {
        match self {
            Value::LogDet => "log10 |det(K N_sa)|",
            Value::SigmaMin => "σ_min(K N_sa)",
        }
    }
}

/// Why a picture cannot be made.
#[derive(Debug, Error)]
pub enum PlotError {
    /// plotters failed to draw.
    #[error("cannot draw the map: {0}")]
    Draw(String),
    /// The PNG could not be encoded or written.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

fn draw_err<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Draw(e.to_string())
}

/// What is drawn.
pub struct Picture<'a> {
    /// The map.
    pub map: &'a Map,
    /// The swept joints' names and units (`rad` or `m`).
    pub axes: [(&'a str, &'a str); 2],
    /// The value shown.
    pub value: Value,
    /// The closed-form curves (empty for robots other than the P6R).
    pub curves: &'a [Curve],
    /// A run's path in the two joints, with its label.
    pub path: Option<(&'a str, &'a [(f64, f64)])>,
    /// The title.
    pub title: &'a str,
}

/// The picture's size in pixels.
pub const SIZE: (u32, u32) = (1100, 850);

/// The legend text of a family.
pub fn family_label(f: Family) -> &'static str {
    match f {
        Family::ElbowAligned => "s3 = 0 (links 2, 3 aligned)",
        Family::WristAligned => "s6 = 0 (wrist axes 5, 7 aligned)",
        Family::WristCentreOnAxis2 => "a2 + a3c3 + a4c34 = 0 (wrist centre)",
        Family::CollisionDirectionUnreachable => "u·y4 = 0 (plane normal ⊥ y4)",
    }
}

fn family_colour(f: Family) -> RGBColor {
    match f {
        Family::ElbowAligned => RGBColor(230, 40, 40),
        Family::WristAligned => RGBColor(255, 150, 0),
        Family::WristCentreOnAxis2 => RGBColor(255, 255, 255),
        Family::CollisionDirectionUnreachable => RGBColor(255, 0, 220),
    }
}

/// The values drawn per cell and the colour scale's bounds.
fn values(p: &Picture) -> (Vec<f64>, f64, f64) {
    let v: Vec<f64> = match p.value {
        Value::LogDet => p.map.det.iter().map(|d| d.abs().log10()).collect(),
        Value::SigmaMin => p.map.sigma_min.clone(),
    };
    let finite = v.iter().copied().filter(|x| x.is_finite());
    let hi = finite.clone().fold(f64::NEG_INFINITY, f64::max);
    let lo = finite.fold(f64::INFINITY, f64::min);
    let (lo, hi) = match p.value {
        // Twelve decades below the largest |det| are enough to see every family.
        Value::LogDet => (lo.max(hi - 12.0), hi),
        Value::SigmaMin => (lo.min(0.0), hi),
    };
    if !(lo.is_finite() && hi.is_finite()) {
        return (v, 0.0, 1.0);
    }
    let hi = if hi > lo { hi } else { lo + 1.0 };
    (v, lo, hi)
}

fn colour(v: f64, lo: f64, hi: f64) -> RGBColor {
    let t = if v.is_finite() {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ViridisRGB.get_color(t as f32)
}

/// Registers the vendored font under `sans-serif` (once), which plotters measures every label
/// with, for pictures and for the SVG plots of the suite report alike.
pub(crate) fn register_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    if *REGISTERED.get_or_init(|| plotters::style::register_font(SANS, FontStyle::Normal, FONT).is_ok()) {
        Ok(())
    } else {
        Err(PlotError::Draw("the vendored font is not a TrueType font".into()))
    }
}

/// Draws the picture into an RGB buffer of [`SIZE`].
pub fn render(p: &Picture) -> Result<Vec<u8>, PlotError> {
    register_font()?;
    let (w, h) = SIZE;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let (main, bar) = root.split_horizontally(w - 150);
        let (cells, lo, hi) = values(p);
        draw_main(&main, p, &cells, lo, hi)?;
        draw_bar(&bar, p.value, lo, hi)?;
        root.present().map_err(draw_err)?;
    }
    Ok(buf)
}

fn draw_main<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Picture,
    cells: &[f64],
    lo: f64,
    hi: f64,
) -> Result<(), PlotError> {
    let [ax, bx] = p.map.spec.axes;
    let (na, nb) = p.map.shape();
    let mut chart = ChartBuilder::on(area)
        .caption(p.title, (SANS, 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(ax.range.0..ax.range.1, bx.range.0..bx.range.1)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(format!("{} ({})", p.axes[0].0, p.axes[0].1))
        .y_desc(format!("{} ({})", p.axes[1].0, p.axes[1].1))
        .label_style((SANS, 16))
        .axis_desc_style((SANS, 18))
        .draw()
        .map_err(draw_err)?;
    // The heat map as one bitmap: each pixel takes the nearest grid value.
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let mut img = vec![0u8; (pw * ph * 3) as usize];
    let nearest = |t: f64, n: usize| ((t * (n - 1) as f64).round() as usize).min(n - 1);
    for py in 0..ph as usize {
        let j = nearest(1.0 - (py as f64 + 0.5) / ph as f64, nb);
        for px in 0..pw as usize {
            let i = nearest((px as f64 + 0.5) / pw as f64, na);
            let c = colour(cells[i * nb + j], lo, hi);
            let o = (py * pw as usize + px) * 3;
            img[o..o + 3].copy_from_slice(&[c.0, c.1, c.2]);
        }
    }
    let bitmap = BitMapElement::with_owned_buffer((ax.range.0, bx.range.1), (pw, ph), img)
        .ok_or_else(|| PlotError::Draw("heat map buffer of the wrong size".into()))?;
    chart.draw_series(std::iter::once(bitmap)).map_err(draw_err)?;
    let mut legend = false;
    for c in p.curves {
        let style = family_colour(c.family).stroke_width(2);
        let label = if c.everywhere {
            format!("{} on the whole map", family_label(c.family))
        } else if c.segments.is_empty() {
            continue;
        } else {
            family_label(c.family).to_string()
        };
        chart
            .draw_series(
                c.segments
                    .iter()
                    .map(|s| PathElement::new(vec![s[0], s[1]], style)),
            )
            .map_err(draw_err)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        legend = true;
    }
    if let Some((label, path)) = p.path {
        let style = BLACK.stroke_width(3);
        chart
            .draw_series(std::iter::once(PathElement::new(path.to_vec(), style)))
            .map_err(draw_err)?
            .label(label.to_string())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        legend = true;
    }
    if legend {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(RGBColor(90, 90, 90).mix(0.85))
            .border_style(BLACK)
            .label_font((SANS, 15).into_font().color(&WHITE))
            .draw()
            .map_err(draw_err)?;
    }
    Ok(())
}

fn draw_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    value: Value,
    lo: f64,
    hi: f64,
) -> Result<(), PlotError> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(52)
        .margin_bottom(70)
        .margin_right(10)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(value.label())
        .label_style((SANS, 15))
        .axis_desc_style((SANS, 17))
        .draw()
        .map_err(draw_err)?;
    let steps = 256;
    chart
        .draw_series((0..steps).map(|k| {
            let a = lo + (hi - lo) * k as f64 / steps as f64;
            let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
            Rectangle::new([(0.0, a), (1.0, b)], colour(0.5 * (a + b), lo, hi).filled())
        }))
        .map_err(draw_err)?;
    Ok(())
}

/// Encodes an RGB buffer of `size` as PNG.
pub fn encode_png(rgb: &[u8], size: (u32, u32), path: &Path) -> Result<Vec<u8>, PlotError> {
    let fail = |e: png::EncodingError| PlotError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(fail)?;
        writer.write_image_data(rgb).map_err(fail)?;
    }
    Ok(out)
}

/// Draws the picture and writes it to `path` as PNG; returns the RGB buffer (for the
/// recording).
pub fn write_png(p: &Picture, path: &Path) -> Result<Vec<u8>, PlotError> {
    let rgb = render(p)?;
    let bytes = encode_png(&rgb, SIZE, path)?;
    std::fs::write(path, bytes).map_err(|e| PlotError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(rgb)
}
