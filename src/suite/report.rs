//! A suite's results as one self-contained HTML page (no network, no external script, style
//! or font): a table of the scenes, sortable by any column, failing scenes first; and per
//! scene a plot of its clearance (with the safety distance) and its tracking errors over
//! time, drawn as inline SVG by plotters.

use std::fmt::Write as _;

use plotters::coord::Shift;
use plotters::prelude::*;
use quick_xml::escape::escape;

use super::{Outcome, Ran, SceneResult, SuiteError, Verdict};

/// The plot's size in pixels.
const PLOT: (u32, u32) = (560, 250);
/// Of which the clearance panel.
const CLEARANCE_HEIGHT: u32 = 140;
/// Errors are drawn from this floor (log scale).
const ERROR_FLOOR: f64 = 1e-12;

const CLEARANCE: RGBColor = RGBColor(31, 119, 180);
const SELF_CLEARANCE: RGBColor = RGBColor(148, 103, 189);
const SAFETY: RGBColor = RGBColor(214, 39, 40);
const POSITION: RGBColor = RGBColor(44, 160, 44);
const ORIENTATION: RGBColor = RGBColor(255, 127, 14);

/// The page: `title` as its heading, scenes failing first (errors, then failures, then
/// passes, each in the suite's order).
pub fn html(title: &str, results: &[SceneResult]) -> Result<String, SuiteError> {
    let mut order: Vec<usize> = (0..results.len()).collect();
    order.sort_by_key(|&i| (results[i].verdict(), i));
    let count = |v: Verdict| results.iter().filter(|r| r.verdict() == v).count();
    let mut page = String::with_capacity(4096 + results.len() * 12_000);
    let title = escape(title);
    let _ = write!(
        page,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}</title>\
         <style>{STYLE}</style></head><body>\n<h1>{title}</h1>\n<p>{} scenes: {} pass, {} fail, \
         {} could not run. Click a column's heading to sort by it; a scene's name leads to its plot.</p>\n\
         <p class=\"legend\">Plots: <b style=\"color:{}\">clearance</b> of the moving links to the \
         obstacles, <b style=\"color:{}\">between links</b>, <b style=\"color:{}\">safety distance</b> \
         (top, m); <b style=\"color:{}\">position error</b> (m) and <b style=\"color:{}\">orientation \
         error</b> (rad), log scale (bottom); time in s.</p>\n",
        results.len(),
        count(Verdict::Pass),
        count(Verdict::Fail),
        count(Verdict::Error),
        css(CLEARANCE),
        css(SELF_CLEARANCE),
        css(SAFETY),
        css(POSITION),
        css(ORIENTATION),
    );
    page.push_str("<table id=\"scenes\"><thead><tr>");
    for h in HEADINGS {
        let _ = write!(page, "<th>{h}</th>");
    }
    page.push_str("</tr></thead><tbody>\n");
    for &i in &order {
        row(&mut page, i, &results[i]);
    }
    page.push_str("</tbody></table>\n");
    for &i in &order {
        section(&mut page, i, &results[i])?;
    }
    let _ = write!(page, "<script>{SCRIPT}</script>\n</body></html>\n");
    Ok(page)
}

const HEADINGS: [&str; 15] = [
    "scene",
    "folder",
    "verdict",
    "status",
    "min clearance (m)",
    "where",
    "max position error (m)",
    "max orientation error (rad)",
    "tracking (s)",
    "avoiding (s)",
    "task relaxed (s)",
    "damped (s)",
    "collision (s)",
    "expectations",
    "run time (s)",
];

fn css(c: RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

/// A cell with a sort key: numbers sort as numbers.
fn num_cell(page: &mut String, v: Option<f64>, text: &str) {
    match v {
        Some(v) if v.is_finite() => {
            let _ = write!(page, "<td data-v=\"{v:e}\">{text}</td>");
        }
        _ => page.push_str("<td data-v=\"\">–</td>"),
    }
}

fn row(page: &mut String, i: usize, r: &SceneResult) {
    let v = r.verdict();
    let _ = write!(
        page,
        "<tr class=\"{}\"><td><a href=\"#s{i}\">{}</a></td><td>{}</td><td>{}</td>",
        v.as_str().to_lowercase(),
        escape(&r.name),
        escape(&r.folder),
        v.as_str()
    );
    match &r.outcome {
        Outcome::Error(e) => {
            let _ = write!(page, "<td colspan=\"11\" class=\"message\">{}</td>", escape(e));
        }
        Outcome::Ran(ran) => {
            let s = &ran.summary;
            let _ = write!(page, "<td>{}</td>", super::status_text(s));
            num_cell(
                page,
                s.min_clearance,
                &s.min_clearance.map(|c| format!("{c:.4}")).unwrap_or_default(),
            );
            let at = s
                .min_clearance_at
                .as_ref()
                .map(|a| format!("{}–{} at {:.3} s", a.link, a.obstacle, a.t))
                .unwrap_or_else(|| "–".into());
            let _ = write!(page, "<td>{}</td>", escape(&at));
            for e in [s.max_position_error, s.max_orientation_error] {
                num_cell(page, Some(e), &format!("{e:.2e}"));
            }
            let t = &s.time_in_regime;
            for x in [t.tracking, t.avoiding, t.task_relaxed, t.damped, t.collision] {
                num_cell(page, Some(x), &format!("{x:.3}"));
            }
            page.push_str("<td>");
            expectations(page, ran);
            page.push_str("</td>");
        }
    }
    num_cell(page, Some(r.seconds), &format!("{:.2}", r.seconds));
    page.push_str("</tr>\n");
}

fn expectations(page: &mut String, ran: &Ran) {
    for e in &ran.summary.expect {
        let _ = write!(
            page,
            "<span class=\"{}\" title=\"expected {}\">{} {} {}</span> ",
            if e.pass { "ok" } else { "bad" },
            escape(&e.expected),
            if e.pass { "ok" } else { "FAIL" },
            escape(&e.key),
            escape(&e.actual)
        );
    }
    if ran.unexpected_collision {
        page.push_str("<span class=\"bad\">FAIL unexpected collision</span>");
    }
    if ran.summary.expect.is_empty() && !ran.unexpected_collision {
        page.push('–');
    }
}

fn section(page: &mut String, i: usize, r: &SceneResult) -> Result<(), SuiteError> {
    let v = r.verdict();
    let _ = writeln!(
        page,
        "<section id=\"s{i}\" class=\"{}\"><h2>{} <small>{} · {}</small></h2>",
        v.as_str().to_lowercase(),
        escape(&r.name),
        escape(r.path.display().to_string()),
        v.as_str()
    );
    match &r.outcome {
        Outcome::Error(e) => {
            let _ = write!(page, "<p class=\"message\">{}</p>", escape(e));
        }
        Outcome::Ran(ran) => {
            let _ = write!(page, "<p>{} · ", ran.summary.status.as_str());
            expectations(page, ran);
            page.push_str("</p>\n");
            page.push_str(&plot(ran).map_err(|message| SuiteError::Plot {
                scene: r.name.clone(),
                message,
            })?);
        }
    }
    page.push_str("</section>\n");
    Ok(())
}

/// The run's plot as an SVG element.
pub fn plot(ran: &Ran) -> Result<String, String> {
    crate::io::plot::register_font().map_err(|e| e.to_string())?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, PLOT).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (top, bottom) = root.split_vertically(CLEARANCE_HEIGHT);
        let s = &ran.series;
        let t_end = s.t.last().copied().unwrap_or(0.0).max(1e-6);
        clearance_panel(&top, ran, t_end).map_err(|e| e.to_string())?;
        error_panel(&bottom, ran, t_end).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn clearance_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    ran: &Ran,
    t_end: f64,
) -> DrawResult<DB> {
    let s = &ran.series;
    let ds = ran.safety_distance;
    let finite = s
        .clearance
        .iter()
        .chain(&s.self_clearance)
        .copied()
        .filter(|c| c.is_finite());
    let (lo, hi) = finite.fold((ds, ds), |(lo, hi), c| (lo.min(c), hi.max(c)));
    // Far-away stretches would flatten the dip that matters: the top is cut at a few safety
    // distances above the lowest point.
    let hi = hi.min(lo.max(0.0) + 4.0 * ds.max(0.02));
    let pad = 0.08 * (hi - lo).max(1e-3);
    let (lo, hi) = (lo - pad, hi + pad);
    let mut chart = ChartBuilder::on(area)
        .margin_top(8)
        .margin_right(12)
        .x_label_area_size(0)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..t_end, lo..hi)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .y_labels(4)
        .y_desc("clearance (m)")
        .label_style(("sans-serif", 11))
        .draw()?;
    chart.draw_series(LineSeries::new([(0.0, ds), (t_end, ds)], SAFETY.stroke_width(1)))?;
    if ds > 0.0 {
        chart.draw_series(LineSeries::new(
            [(0.0, 0.0), (t_end, 0.0)],
            BLACK.mix(0.3).stroke_width(1),
        ))?;
    }
    for (values, colour) in [(&s.clearance, CLEARANCE), (&s.self_clearance, SELF_CLEARANCE)] {
        // Gaps where no pair was measured.
        let mut run: Vec<(f64, f64)> = Vec::new();
        for (t, c) in s.t.iter().zip(values.iter()) {
            if c.is_finite() {
                run.push((*t, c.clamp(lo, hi)));
            } else if !run.is_empty() {
                chart.draw_series(LineSeries::new(std::mem::take(&mut run), colour.stroke_width(2)))?;
            }
        }
        if !run.is_empty() {
            chart.draw_series(LineSeries::new(run, colour.stroke_width(2)))?;
        }
    }
    Ok(())
}

fn error_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, ran: &Ran, t_end: f64) -> DrawResult<DB> {
    let s = &ran.series;
    let top = s
        .position_error
        .iter()
        .chain(&s.orientation_error)
        .copied()
        .filter(|e| e.is_finite())
        .fold(1e-9, f64::max);
    let hi = 10f64.powf(top.log10().ceil() + 0.2);
    let mut chart = ChartBuilder::on(area)
        .margin_right(12)
        .margin_bottom(4)
        .x_label_area_size(28)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..t_end, (ERROR_FLOOR..hi).log_scale())?;
    chart
        .configure_mesh()
        .disable_mesh()
        .y_labels(3)
        .x_labels(6)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .x_desc("t (s)")
        .y_desc("error")
        .label_style(("sans-serif", 11))
        .draw()?;
    for (values, colour) in [(&s.position_error, POSITION), (&s.orientation_error, ORIENTATION)] {
        chart.draw_series(LineSeries::new(
            s.t.iter()
                .zip(values.iter())
                .map(|(t, e)| (*t, e.clamp(ERROR_FLOOR, hi))),
            colour.stroke_width(2),
        ))?;
    }
    Ok(())
}

const STYLE: &str = "body{font-family:sans-serif;margin:1.5em;color:#222}\
table{border-collapse:collapse;font-size:13px}\
th,td{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:top}\
th{background:#eee;cursor:pointer;position:sticky;top:0}\
tr.fail td:nth-child(3){background:#fbb}tr.error td:nth-child(3){background:#f99}\
tr.pass td:nth-child(3){background:#cfc}\
td span.ok,td span.bad{display:block;white-space:nowrap}.bad{color:#b00;font-weight:bold}.ok{color:#070}.message{color:#b00}\
section{margin:1.5em 0;border-top:1px solid #ccc}section h2{font-size:16px}\
section small{font-weight:normal;color:#666}.legend{font-size:13px}";

/// Sorts the table by a clicked column (numbers by their `data-v`), again to reverse.
const SCRIPT: &str = "document.querySelectorAll('#scenes th').forEach(function(th,i){\
th.addEventListener('click',function(){var b=th.closest('table').tBodies[0];\
var rows=Array.prototype.slice.call(b.rows);var up=th.dataset.up!=='1';th.dataset.up=up?'1':'0';\
function key(r){var c=r.cells[i];if(!c)return '';return c.dataset.v!==undefined?c.dataset.v:c.textContent;}\
rows.sort(function(a,c){var x=key(a),y=key(c),nx=parseFloat(x),ny=parseFloat(y);\
var d=(!isNaN(nx)&&!isNaN(ny))?nx-ny:String(x).localeCompare(String(y));return up?d:-d;});\
rows.forEach(function(r){b.appendChild(r);});});});";
