//! SVG figures from plain data, for session reports and audits: time series (several named
//! series on one chart) and an x–y drawing of the foot path over the workspace with the
//! mechanism at a few poses.
//!
//! Drawn with plotters' SVG backend, which writes `<text>` elements itself: with plotters'
//! default features off, its "naive" font only estimates text extents for layout, so captions,
//! axis labels, tick labels and legends work without any system font (the viewer renders them).
//! Figures are rendered into a string first, so the same data always gives the same bytes.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use thiserror::Error;

/// A named series of (x, y) points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

impl Series {
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
        }
    }
}

/// Several series against time on one chart.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeSeriesChart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

/// The mechanism at one pose: each polyline is a chain of joint positions (m).
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    pub label: String,
    pub polylines: Vec<Vec<(f64, f64)>>,
}

/// The foot path over the workspace outline, with the mechanism at a few poses, drawn to scale.
#[derive(Debug, Clone, PartialEq)]
pub struct MechanismDrawing {
    pub title: String,
    /// Closed by the drawing (last point joined to the first); may be empty.
    pub workspace_outline: Vec<(f64, f64)>,
    pub foot_path: Vec<(f64, f64)>,
    pub poses: Vec<Pose>,
}

/// One session's range of one joint, for [`range_progress_svg`].
#[derive(Debug, Clone, PartialEq)]
pub struct RangeBar {
    /// Under the bar (the session's number).
    pub label: String,
    /// [lo, hi] reached; None when nothing was recorded.
    pub reached: Option<[f64; 2]>,
    /// [lo, hi] prescribed.
    pub prescribed: Option<[f64; 2]>,
    /// Marked: a protective stop ended or interrupted the session.
    pub stopped: bool,
}

/// The range of one joint over sessions, against the range prescribed.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeProgressChart {
    pub title: String,
    pub y_label: String,
    pub bars: Vec<RangeBar>,
}

/// Why a figure could not be drawn or written.
#[derive(Debug, Error)]
pub enum PlotError {
    #[error("{figure}: nothing to plot")]
    NoData { figure: String },
    #[error("{figure}: {item} has a non-finite point at index {index}: ({x}, {y})")]
    NonFinite {
        figure: String,
        item: String,
        index: usize,
        x: f64,
        y: f64,
    },
    #[error("{figure}: drawing failed: {message}")]
    Drawing { figure: String, message: String },
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

const TIME_SERIES_SIZE: (u32, u32) = (960, 540);
const DRAWING_SIZE: (u32, u32) = (800, 800);
const FONT: &str = "sans-serif";

/// Distinct colours, cycled (Tableau 10).
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn colour(index: usize) -> RGBColor {
    PALETTE[index % PALETTE.len()]
}

/// Renders a time-series chart to an SVG string.
pub fn time_series_svg(chart: &TimeSeriesChart) -> Result<String, PlotError> {
    let figure = &chart.title;
    if chart.series.iter().all(|s| s.points.is_empty()) {
        return Err(PlotError::NoData {
            figure: figure.clone(),
        });
    }
    for s in &chart.series {
        check_finite(figure, &format!("series {:?}", s.name), &s.points)?;
    }
    let all = chart.series.iter().flat_map(|s| s.points.iter().copied());
    let (x_range, y_range) = bounds(all).ok_or_else(|| PlotError::NoData {
        figure: figure.clone(),
    })?;
    let x_range = padded(x_range, 0.0);
    let y_range = padded(y_range, 0.05);

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, TIME_SERIES_SIZE).into_drawing_area();
        let fail = drawing_error(figure);
        root.fill(&WHITE).map_err(&fail)?;
        let mut ctx = ChartBuilder::on(&root)
            .caption(&chart.title, (FONT, 22))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
            .map_err(&fail)?;
        ctx.configure_mesh()
            .x_desc(chart.x_label.as_str())
            .y_desc(chart.y_label.as_str())
            .x_label_formatter(&tick_label)
            .y_label_formatter(&tick_label)
            .label_style((FONT, 14))
            .draw()
            .map_err(&fail)?;
        for (i, s) in chart.series.iter().enumerate() {
            let c = colour(i);
            ctx.draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
                .map_err(&fail)?
                .label(s.name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2))
                });
        }
        ctx.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(&fail)?;
        root.present().map_err(&fail)?;
    }
    Ok(svg)
}

/// Renders a range-over-sessions chart to an SVG string: per session, the prescribed range as
/// a grey box, the range reached as a blue bar inside it, a red cross over a session a
/// protective stop ended.
pub fn range_progress_svg(chart: &RangeProgressChart) -> Result<String, PlotError> {
    let figure = &chart.title;
    let ends = |b: &RangeBar| {
        b.reached
            .into_iter()
            .chain(b.prescribed)
            .flat_map(|[lo, hi]| [(0.0, lo), (0.0, hi)])
            .collect::<Vec<_>>()
    };
    for (i, b) in chart.bars.iter().enumerate() {
        check_finite(figure, &format!("session {i} ({})", b.label), &ends(b))?;
    }
    let all: Vec<(f64, f64)> = chart.bars.iter().flat_map(ends).collect();
    let (_, y_range) = bounds(all.into_iter()).ok_or_else(|| PlotError::NoData {
        figure: figure.clone(),
    })?;
    let y_range = padded(y_range, 0.1);
    let n = chart.bars.len();
    let x_range = (-0.6, n as f64 - 0.4);
    let labels: Vec<String> = chart.bars.iter().map(|b| b.label.clone()).collect();
    let label_of = move |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
            labels[i as usize].clone()
        } else {
            String::new()
        }
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, TIME_SERIES_SIZE).into_drawing_area();
        let fail = drawing_error(figure);
        root.fill(&WHITE).map_err(&fail)?;
        let mut ctx = drawing_chart(&root, &chart.title, x_range, y_range).map_err(&fail)?;
        ctx.configure_mesh()
            .x_desc("session (in start order)")
            .y_desc(chart.y_label.as_str())
            .x_labels(n.clamp(1, 24))
            .x_label_formatter(&label_of)
            .y_label_formatter(&tick_label)
            .disable_x_mesh()
            .label_style((FONT, 14))
            .draw()
            .map_err(&fail)?;
        let grey = RGBColor(200, 200, 200);
        let blue = colour(0);
        let red = colour(3);
        let boxes = chart.bars.iter().enumerate().filter_map(|(i, b)| {
            b.prescribed.map(|[lo, hi]| {
                let x = i as f64;
                Rectangle::new([(x - 0.4, lo), (x + 0.4, hi)], grey.mix(0.6).filled())
            })
        });
        ctx.draw_series(boxes)
            .map_err(&fail)?
            .label("prescribed")
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 24, y + 6)], grey.filled()));
        let bars = chart.bars.iter().enumerate().filter_map(|(i, b)| {
            b.reached.map(|[lo, hi]| {
                let x = i as f64;
                Rectangle::new([(x - 0.18, lo), (x + 0.18, hi)], blue.filled())
            })
        });
        ctx.draw_series(bars)
            .map_err(&fail)?
            .label("reached")
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 24, y + 6)], blue.filled()));
        let top = y_range.1 - 0.04 * (y_range.1 - y_range.0);
        let stops = chart
            .bars
            .iter()
            .enumerate()
            .filter(|(_, b)| b.stopped)
            .map(|(i, _)| Cross::new((i as f64, top), 8, red.stroke_width(3)));
        ctx.draw_series(stops)
            .map_err(&fail)?
            .label("protective stop")
            .legend(move |(x, y)| Cross::new((x + 12, y), 6, red.stroke_width(3)));
        ctx.configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(&fail)?;
        root.present().map_err(&fail)?;
    }
    Ok(svg)
}

/// Renders the mechanism drawing to an SVG string, with equal scales on x and y.
pub fn mechanism_svg(drawing: &MechanismDrawing) -> Result<String, PlotError> {
    let figure = &drawing.title;
    check_finite(figure, "workspace outline", &drawing.workspace_outline)?;
    check_finite(figure, "foot path", &drawing.foot_path)?;
    for pose in &drawing.poses {
        for line in &pose.polylines {
            check_finite(figure, &format!("pose {:?}", pose.label), line)?;
        }
    }
    let all = drawing
        .workspace_outline
        .iter()
        .chain(&drawing.foot_path)
        .chain(
            drawing
                .poses
                .iter()
                .flat_map(|p| p.polylines.iter().flatten()),
        )
        .copied();
    let (x_range, y_range) = bounds(all).ok_or_else(|| PlotError::NoData {
        figure: figure.clone(),
    })?;
    let (x_range, y_range) = (padded(x_range, 0.05), padded(y_range, 0.05));
    let fail = drawing_error(figure);

    // The plotting area's pixel size does not depend on the ranges (fixed label areas), so a
    // first layout gives it and the ranges are then widened to equal metres per pixel.
    let (w, h) = {
        let mut scratch = String::new();
        let root = SVGBackend::with_string(&mut scratch, DRAWING_SIZE).into_drawing_area();
        let ctx = drawing_chart(&root, &drawing.title, x_range, y_range).map_err(&fail)?;
        ctx.plotting_area().dim_in_pixel()
    };
    let (x_range, y_range) = equal_scale(x_range, y_range, w.max(1), h.max(1));

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, DRAWING_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(&fail)?;
        let mut ctx = drawing_chart(&root, &drawing.title, x_range, y_range).map_err(&fail)?;
        ctx.configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .x_label_formatter(&tick_label)
            .y_label_formatter(&tick_label)
            .label_style((FONT, 14))
            .draw()
            .map_err(&fail)?;
        if !drawing.workspace_outline.is_empty() {
            let mut outline = drawing.workspace_outline.clone();
            outline.push(outline[0]);
            let grey = RGBColor(120, 120, 120);
            ctx.draw_series(DashedLineSeries::new(outline, 8, 5, grey.stroke_width(1)))
                .map_err(&fail)?
                .label("workspace")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], grey));
        }
        for (i, pose) in drawing.poses.iter().enumerate() {
            let c = colour(if i >= 3 { i + 1 } else { i });
            for (j, line) in pose.polylines.iter().enumerate() {
                let series = ctx
                    .draw_series(LineSeries::new(line.iter().copied(), c.stroke_width(3)))
                    .map_err(&fail)?;
                if j == 0 {
                    series.label(pose.label.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3))
                    });
                }
                ctx.draw_series(line.iter().map(|&p| Circle::new(p, 4, c.filled())))
                    .map_err(&fail)?;
            }
        }
        // The foot path last, on top of the poses it passes through.
        if !drawing.foot_path.is_empty() {
            let c = colour(3);
            ctx.draw_series(LineSeries::new(
                drawing.foot_path.iter().copied(),
                c.stroke_width(2),
            ))
            .map_err(&fail)?
            .label("foot path")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
        }
        ctx.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(&fail)?;
        root.present().map_err(&fail)?;
    }
    Ok(svg)
}

/// Writes [`time_series_svg`] to `path`.
pub fn write_time_series(path: &Path, chart: &TimeSeriesChart) -> Result<(), PlotError> {
    write(path, &time_series_svg(chart)?)
}

/// Writes [`mechanism_svg`] to `path`.
pub fn write_mechanism_drawing(path: &Path, drawing: &MechanismDrawing) -> Result<(), PlotError> {
    write(path, &mechanism_svg(drawing)?)
}

fn write(path: &Path, svg: &str) -> Result<(), PlotError> {
    std::fs::write(path, svg).map_err(|source| PlotError::Io {
        path: path.to_path_buf(),
        source,
    })
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn drawing_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    title: &str,
    x: (f64, f64),
    y: (f64, f64),
) -> Result<Chart<'a, 'b>, DrawingAreaErrorKind<<SVGBackend<'b> as DrawingBackend>::ErrorType>> {
    ChartBuilder::on(root)
        .caption(title, (FONT, 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
}

fn drawing_error<E: std::fmt::Display>(figure: &str) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Drawing {
        figure: figure.to_owned(),
        message: e.to_string(),
    }
}

/// Tick values without float noise (0.30000000000000004) or a negative zero.
fn tick_label(value: &f64) -> String {
    let rounded = (value * 1e9).round() / 1e9 + 0.0;
    format!("{rounded}")
}

fn check_finite(figure: &str, item: &str, points: &[(f64, f64)]) -> Result<(), PlotError> {
    match points
        .iter()
        .enumerate()
        .find(|(_, (x, y))| !x.is_finite() || !y.is_finite())
    {
        Some((index, &(x, y))) => Err(PlotError::NonFinite {
            figure: figure.to_owned(),
            item: item.to_owned(),
            index,
            x,
            y,
        }),
        None => Ok(()),
    }
}

/// ((x_min, x_max), (y_min, y_max)) of the points, `None` if there are none.
fn bounds(points: impl Iterator<Item = (f64, f64)>) -> Option<((f64, f64), (f64, f64))> {
    points.fold(None, |acc, (x, y)| {
        Some(match acc {
            None => ((x, x), (y, y)),
            Some(((x0, x1), (y0, y1))) => ((x0.min(x), x1.max(x)), (y0.min(y), y1.max(y))),
        })
    })
}

/// Widens a range by `fraction` of its span on each side; a degenerate range gets a unit span
/// (or 10 % of its magnitude) so that the axis can be drawn.
fn padded((lo, hi): (f64, f64), fraction: f64) -> (f64, f64) {
    let span = hi - lo;
    if span <= f64::EPSILON * lo.abs().max(hi.abs()).max(1.0) {
        let half = 0.1 * lo.abs().max(1.0) / 2.0;
        return (lo - half, hi + half);
    }
    (lo - fraction * span, hi + fraction * span)
}

/// Widens one of the ranges so that both have the same units per pixel.
fn equal_scale(x: (f64, f64), y: (f64, f64), w: u32, h: u32) -> ((f64, f64), (f64, f64)) {
    let (sx, sy) = (x.1 - x.0, y.1 - y.0);
    let scale = (sx / f64::from(w)).max(sy / f64::from(h));
    let widen = |(lo, hi): (f64, f64), span: f64| {
        let mid = 0.5 * (lo + hi);
        (mid - span / 2.0, mid + span / 2.0)
    };
    (
        widen(x, scale * f64::from(w)),
        widen(y, scale * f64::from(h)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_scale_gives_equal_units_per_pixel() {
        let (x, y) = equal_scale((0.0, 2.0), (0.0, 0.5), 400, 300);
        let ux = (x.1 - x.0) / 400.0;
        let uy = (y.1 - y.0) / 300.0;
        assert!((ux - uy).abs() < 1e-15);
        assert!(x.0 <= 0.0 && x.1 >= 2.0 && y.0 <= 0.0 && y.1 >= 0.5);
    }

    #[test]
    fn degenerate_ranges_are_widened() {
        let (lo, hi) = padded((3.0, 3.0), 0.05);
        assert!(lo < 3.0 && hi > 3.0);
    }
}
