//! SVG figures from plain data, for session reports and audits: time series (measured series
//! over their dashed references, light min–max bands, limit lines, event markers and shaded
//! pauses) and a to-scale drawing of the heel's path over the workspace with the device and
//! the leg at a few poses.
//!
//! Drawn with plotters' SVG backend, which writes `<text>` elements itself: with plotters'
//! default features off, its "naive" font only estimates text extents for layout, so captions,
//! axis labels, tick labels and legends work without any system font (the viewer renders them).
//! Figures are rendered into a string first, so the same data always gives the same bytes.
//!
//! A session records a sample every control period, far more than a figure has pixels: every
//! trace is decimated to the plotting area's pixel columns, keeping each column's smallest and
//! largest value in time order ([`decimate_columns`]), so a figure stays small enough for a
//! browser to open at once while every peak a pixel can show survives. Legends sit below the
//! plotting area, never over the data.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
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

/// A series drawn as the light band between its smallest and largest value in each pixel
/// column (e.g. a torque whose ripple would hide the traces drawn over it).
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub series: Series,
    /// The palette colour: the index of the measured series it belongs with.
    pub colour: usize,
}

/// A horizontal line at `value` (a limit or a threshold), labelled.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitLine {
    pub label: String,
    pub value: f64,
}

/// A vertical line at time `t` (an event), labelled.
#[derive(Debug, Clone, PartialEq)]
pub struct EventMarker {
    pub label: String,
    pub t: f64,
}

/// A shaded time span (e.g. a pause of the routine).
#[derive(Debug, Clone, PartialEq)]
pub struct TimeSpan {
    pub label: String,
    pub start: f64,
    pub end: f64,
}

/// What a time-series chart shows besides its measured series. References are drawn first,
/// dashed, in the colour of the measured series of the same index, so the measurement is on
/// top; bands lie under everything; limit lines, markers and spans are labelled in the legend.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Annotations {
    pub references: Vec<Series>,
    pub bands: Vec<Band>,
    pub limits: Vec<LimitLine>,
    pub markers: Vec<EventMarker>,
    pub spans: Vec<TimeSpan>,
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

/// The device and the leg at one pose, each a set of polylines of joint positions (m).
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceLegPose {
    /// Shown at the heel (the last point of the first leg polyline, else of the first device one).
    pub label: String,
    pub device: Vec<Vec<(f64, f64)>>,
    pub leg: Vec<Vec<(f64, f64)>>,
}

/// The heel's path over the device's workspace, with the device and the leg at a few poses in
/// two labelled colours, the path on top; drawn to scale.
#[derive(Debug, Clone, PartialEq)]
pub struct HeelPathDrawing {
    pub title: String,
    /// Closed by the drawing (last point joined to the first); may be empty.
    pub workspace_outline: Vec<(f64, f64)>,
    pub heel_path: Vec<(f64, f64)>,
    /// The path's name in the legend.
    pub path_label: String,
    /// Drawn from light to dark in order (the last pose darkest).
    pub poses: Vec<DeviceLegPose>,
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

const TIME_SERIES_WIDTH: u32 = 960;
/// Pixel rows of a time series' chart (title, axes, data); its legend is below them.
pub const TIME_SERIES_CHART_HEIGHT: u32 = 540;
/// Pixel width and rows of a drawing's chart; its legend is below them.
pub const DRAWING_SIZE: u32 = 800;
const LEGEND_ROW: u32 = 22;
const LEGEND_COLUMN: u32 = 310;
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
const LIMIT_COLOUR: RGBColor = RGBColor(200, 0, 0);
const MARKER_COLOUR: RGBColor = RGBColor(90, 90, 90);
const SPAN_COLOUR: RGBColor = RGBColor(150, 150, 150);
const DEVICE_COLOUR: RGBColor = PALETTE[0];
const LEG_COLOUR: RGBColor = PALETTE[1];
const HEEL_PATH_COLOUR: RGBColor = RGBColor(0, 0, 0);

fn colour(index: usize) -> RGBColor {
    PALETTE[index % PALETTE.len()]
}

/// What a legend row shows before its label.
#[derive(Clone, Copy)]
enum Swatch {
    Line(RGBAColor, u32),
    Dashed(RGBAColor),
    Fill(RGBAColor),
}

struct LegendEntry {
    swatch: Swatch,
    label: String,
}

/// Renders a time-series chart to an SVG string.
pub fn time_series_svg(chart: &TimeSeriesChart) -> Result<String, PlotError> {
    annotated_time_series_svg(chart, &Annotations::default())
}

/// Renders a time-series chart with its references, bands, limits, events and spans.
pub fn annotated_time_series_svg(
    chart: &TimeSeriesChart,
    notes: &Annotations,
) -> Result<String, PlotError> {
    let figure = &chart.title;
    let traces = chart
        .series
        .iter()
        .chain(&notes.references)
        .chain(notes.bands.iter().map(|b| &b.series));
    if traces.clone().all(|s| s.points.is_empty()) {
        return Err(PlotError::NoData {
            figure: figure.clone(),
        });
    }
    for s in traces.clone() {
        check_finite(figure, &format!("series {:?}", s.name), &s.points)?;
    }
    for l in &notes.limits {
        check_finite(figure, &format!("limit {:?}", l.label), &[(0.0, l.value)])?;
    }
    for m in &notes.markers {
        check_finite(figure, &format!("marker {:?}", m.label), &[(m.t, 0.0)])?;
    }
    for s in &notes.spans {
        check_finite(figure, &format!("span {:?}", s.label), &[(s.start, s.end)])?;
    }
    let data = traces.flat_map(|s| s.points.iter().copied());
    let (x_range, y_range) = bounds(data).ok_or_else(|| PlotError::NoData {
        figure: figure.clone(),
    })?;
    // Limits widen the y range: how close a trace comes to its limit is the point of drawing it.
    let y_range = notes
        .limits
        .iter()
        .fold(y_range, |(lo, hi), l| (lo.min(l.value), hi.max(l.value)));
    let x_range = padded(x_range, 0.0);
    let y_range = padded(y_range, 0.05);

    let mut legend = Vec::new();
    for (i, s) in chart.series.iter().enumerate() {
        legend.push(LegendEntry {
            swatch: Swatch::Line(colour(i).to_rgba(), 2),
            label: s.name.clone(),
        });
    }
    for (i, s) in notes.references.iter().enumerate() {
        legend.push(LegendEntry {
            swatch: Swatch::Dashed(colour(i).to_rgba()),
            label: s.name.clone(),
        });
    }
    for b in &notes.bands {
        legend.push(LegendEntry {
            swatch: Swatch::Fill(colour(b.colour).mix(0.3)),
            label: b.series.name.clone(),
        });
    }
    for l in &notes.limits {
        legend.push(LegendEntry {
            swatch: Swatch::Dashed(LIMIT_COLOUR.to_rgba()),
            label: l.label.clone(),
        });
    }
    for m in &notes.markers {
        legend.push(LegendEntry {
            swatch: Swatch::Line(MARKER_COLOUR.to_rgba(), 1),
            label: format!("{} (t {:.2} s)", m.label, m.t),
        });
    }
    let mut span_labels: Vec<&str> = notes.spans.iter().map(|s| s.label.as_str()).collect();
    span_labels.dedup();
    for label in span_labels {
        legend.push(LegendEntry {
            swatch: Swatch::Fill(SPAN_COLOUR.mix(0.2)),
            label: label.to_owned(),
        });
    }
    let legend_height = legend_height(legend.len(), TIME_SERIES_WIDTH);

    let mut svg = String::new();
    {
        let size = (TIME_SERIES_WIDTH, TIME_SERIES_CHART_HEIGHT + legend_height);
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        let fail = drawing_error(figure);
        root.fill(&WHITE).map_err(&fail)?;
        let (upper, lower) = root.split_vertically(TIME_SERIES_CHART_HEIGHT);
        let mut ctx = ChartBuilder::on(&upper)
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
        let columns = ctx.plotting_area().dim_in_pixel().0.max(1) as usize;
        for s in &notes.spans {
            ctx.draw_series(std::iter::once(Rectangle::new(
                [(s.start, y_range.0), (s.end, y_range.1)],
                SPAN_COLOUR.mix(0.2).filled(),
            )))
            .map_err(&fail)?;
        }
        for b in &notes.bands {
            let envelope = band_envelope(&b.series.points, x_range, columns);
            ctx.draw_series(std::iter::once(Polygon::new(
                envelope,
                colour(b.colour).mix(0.3).filled(),
            )))
            .map_err(&fail)?;
        }
        for (i, s) in notes.references.iter().enumerate() {
            let points = decimate_columns(&s.points, x_range, columns);
            ctx.draw_series(DashedLineSeries::new(
                points,
                10,
                6,
                colour(i).mix(0.8).stroke_width(2),
            ))
            .map_err(&fail)?;
        }
        for (i, s) in chart.series.iter().enumerate() {
            let points = decimate_columns(&s.points, x_range, columns);
            ctx.draw_series(LineSeries::new(points, colour(i).stroke_width(2)))
                .map_err(&fail)?;
        }
        for l in &notes.limits {
            ctx.draw_series(DashedLineSeries::new(
                [(x_range.0, l.value), (x_range.1, l.value)],
                8,
                5,
                LIMIT_COLOUR.stroke_width(1),
            ))
            .map_err(&fail)?;
        }
        for m in &notes.markers {
            ctx.draw_series(LineSeries::new(
                [(m.t, y_range.0), (m.t, y_range.1)],
                MARKER_COLOUR.stroke_width(1),
            ))
            .map_err(&fail)?;
            ctx.draw_series(std::iter::once(Text::new(
                m.label.clone(),
                (m.t, y_range.1),
                (FONT, 13).into_font().color(&MARKER_COLOUR),
            )))
            .map_err(&fail)?;
        }
        draw_legend(&lower, &legend).map_err(&fail)?;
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
        let root = SVGBackend::with_string(&mut svg, (TIME_SERIES_WIDTH, TIME_SERIES_CHART_HEIGHT))
            .into_drawing_area();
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

/// Renders the mechanism drawing to an SVG string, with equal scales on x and y: each pose's
/// polylines are drawn as the device's, the foot path on top.
pub fn mechanism_svg(drawing: &MechanismDrawing) -> Result<String, PlotError> {
    heel_path_svg(&HeelPathDrawing {
        title: drawing.title.clone(),
        workspace_outline: drawing.workspace_outline.clone(),
        heel_path: drawing.foot_path.clone(),
        path_label: "foot path".into(),
        poses: drawing
            .poses
            .iter()
            .map(|p| DeviceLegPose {
                label: p.label.clone(),
                device: p.polylines.clone(),
                leg: Vec::new(),
            })
            .collect(),
    })
}

/// Renders the heel-path drawing to an SVG string, with equal scales on x and y.
pub fn heel_path_svg(drawing: &HeelPathDrawing) -> Result<String, PlotError> {
    let figure = &drawing.title;
    check_finite(figure, "workspace outline", &drawing.workspace_outline)?;
    check_finite(figure, "heel path", &drawing.heel_path)?;
    for pose in &drawing.poses {
        for line in pose.device.iter().chain(&pose.leg) {
            check_finite(figure, &format!("pose {:?}", pose.label), line)?;
        }
    }
    let all = drawing
        .workspace_outline
        .iter()
        .chain(&drawing.heel_path)
        .chain(
            drawing
                .poses
                .iter()
                .flat_map(|p| p.device.iter().chain(&p.leg).flatten()),
        )
        .copied();
    let (x_range, y_range) = bounds(all).ok_or_else(|| PlotError::NoData {
        figure: figure.clone(),
    })?;
    let (x_range, y_range) = (padded(x_range, 0.05), padded(y_range, 0.05));
    let fail = drawing_error(figure);

    let mut legend = Vec::new();
    if !drawing.workspace_outline.is_empty() {
        legend.push(LegendEntry {
            swatch: Swatch::Dashed(RGBColor(120, 120, 120).to_rgba()),
            label: "workspace (device margin ≥ 0.1)".into(),
        });
    }
    if drawing.poses.iter().any(|p| !p.device.is_empty()) {
        legend.push(LegendEntry {
            swatch: Swatch::Line(DEVICE_COLOUR.to_rgba(), 3),
            label: "device: links and ground".into(),
        });
    }
    if drawing.poses.iter().any(|p| !p.leg.is_empty()) {
        legend.push(LegendEntry {
            swatch: Swatch::Line(LEG_COLOUR.to_rgba(), 3),
            label: "leg: thigh and shank".into(),
        });
    }
    if !drawing.heel_path.is_empty() {
        legend.push(LegendEntry {
            swatch: Swatch::Line(HEEL_PATH_COLOUR.to_rgba(), 2),
            label: drawing.path_label.clone(),
        });
    }
    for (i, pose) in drawing.poses.iter().enumerate() {
        legend.push(LegendEntry {
            swatch: Swatch::Fill(DEVICE_COLOUR.mix(pose_alpha(i, drawing.poses.len()))),
            label: format!("{}: {}", i + 1, pose.label),
        });
    }
    let legend_height = legend_height(legend.len(), DRAWING_SIZE);

    // The plotting area's pixel size does not depend on the ranges (fixed label areas), so a
    // first layout gives it and the ranges are then widened to equal metres per pixel.
    let (w, h) = {
        let mut scratch = String::new();
        let root =
            SVGBackend::with_string(&mut scratch, (DRAWING_SIZE, DRAWING_SIZE)).into_drawing_area();
        let ctx = drawing_chart(&root, &drawing.title, x_range, y_range).map_err(&fail)?;
        ctx.plotting_area().dim_in_pixel()
    };
    let (x_range, y_range) = equal_scale(x_range, y_range, w.max(1), h.max(1));
    let pixel = (x_range.1 - x_range.0) / f64::from(w.max(1));

    let mut svg = String::new();
    {
        let size = (DRAWING_SIZE, DRAWING_SIZE + legend_height);
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(&fail)?;
        let (upper, lower) = root.split_vertically(DRAWING_SIZE);
        let mut ctx = drawing_chart(&upper, &drawing.title, x_range, y_range).map_err(&fail)?;
        ctx.configure_mesh()
            .x_desc("x (m), device frame: toward Q2's axis")
            .y_desc("y (m), device frame: up")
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
                .map_err(&fail)?;
        }
        let n = drawing.poses.len();
        for (i, pose) in drawing.poses.iter().enumerate() {
            let alpha = pose_alpha(i, n);
            for (lines, c) in [(&pose.device, DEVICE_COLOUR), (&pose.leg, LEG_COLOUR)] {
                for line in lines {
                    ctx.draw_series(LineSeries::new(
                        line.iter().copied(),
                        c.mix(alpha).stroke_width(3),
                    ))
                    .map_err(&fail)?;
                    ctx.draw_series(
                        line.iter()
                            .map(|&p| Circle::new(p, 3, c.mix(alpha).filled())),
                    )
                    .map_err(&fail)?;
                }
            }
            let heel = pose
                .leg
                .first()
                .or(pose.device.first())
                .and_then(|l| l.last());
            if let Some(&(x, y)) = heel {
                ctx.draw_series(std::iter::once(Text::new(
                    format!("{}", i + 1),
                    (x + 6.0 * pixel, y - 4.0 * pixel),
                    (FONT, 14).into_font().color(&BLACK),
                )))
                .map_err(&fail)?;
            }
        }
        // The heel path last, on top of the poses it passes through.
        if !drawing.heel_path.is_empty() {
            let path = thin_path(&drawing.heel_path, pixel);
            ctx.draw_series(LineSeries::new(path, HEEL_PATH_COLOUR.stroke_width(2)))
                .map_err(&fail)?;
        }
        draw_legend(&lower, &legend).map_err(&fail)?;
        root.present().map_err(&fail)?;
    }
    Ok(svg)
}

/// Light to dark, so the order of the poses reads at a glance.
fn pose_alpha(i: usize, n: usize) -> f64 {
    if n <= 1 {
        1.0
    } else {
        0.35 + 0.65 * i as f64 / (n - 1) as f64
    }
}

fn legend_height(entries: usize, width: u32) -> u32 {
    let per_row = ((width - 32) / LEGEND_COLUMN).max(1) as usize;
    let rows = entries.div_ceil(per_row) as u32;
    if rows == 0 { 0 } else { rows * LEGEND_ROW + 12 }
}

/// The legend as rows of swatch and label in columns, in its own strip under the chart.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let per_row = ((area.dim_in_pixel().0.saturating_sub(32)) / LEGEND_COLUMN).max(1) as usize;
    for (k, entry) in entries.iter().enumerate() {
        let x = 24 + (k % per_row) as i32 * LEGEND_COLUMN as i32;
        let y = 6 + (k / per_row) as i32 * LEGEND_ROW as i32 + LEGEND_ROW as i32 / 2;
        match entry.swatch {
            Swatch::Line(c, width) => {
                area.draw(&PathElement::new(
                    vec![(x, y), (x + 28, y)],
                    c.stroke_width(width),
                ))?;
            }
            Swatch::Dashed(c) => {
                for dx in [0, 11, 22] {
                    area.draw(&PathElement::new(
                        vec![(x + dx, y), (x + dx + 6, y)],
                        c.stroke_width(2),
                    ))?;
                }
            }
            Swatch::Fill(c) => {
                area.draw(&Rectangle::new([(x, y - 6), (x + 28, y + 6)], c.filled()))?;
            }
        }
        area.draw(&Text::new(
            entry.label.clone(),
            (x + 36, y - 7),
            (FONT, 14).into_font(),
        ))?;
    }
    Ok(())
}

/// Writes [`time_series_svg`] to `path`.
pub fn write_time_series(path: &Path, chart: &TimeSeriesChart) -> Result<(), PlotError> {
    write(path, &time_series_svg(chart)?)
}

/// Writes [`annotated_time_series_svg`] to `path`.
pub fn write_annotated_time_series(
    path: &Path,
    chart: &TimeSeriesChart,
    notes: &Annotations,
) -> Result<(), PlotError> {
    write(path, &annotated_time_series_svg(chart, notes)?)
}

/// Writes [`mechanism_svg`] to `path`.
pub fn write_mechanism_drawing(path: &Path, drawing: &MechanismDrawing) -> Result<(), PlotError> {
    write(path, &mechanism_svg(drawing)?)
}

/// Writes [`heel_path_svg`] to `path`.
pub fn write_heel_path_drawing(path: &Path, drawing: &HeelPathDrawing) -> Result<(), PlotError> {
    write(path, &heel_path_svg(drawing)?)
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
    root: &'a DrawingArea<SVGBackend<'b>, Shift>,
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

/// The pixel column of `x` among `columns` across `x_range`.
fn column(x: f64, (lo, hi): (f64, f64), columns: usize) -> usize {
    let f = if hi > lo { (x - lo) / (hi - lo) } else { 0.0 };
    ((f * columns as f64) as usize).min(columns.saturating_sub(1))
}

/// The points of a time series (x increasing) reduced to at most two a pixel column: each
/// column's smallest and largest value, in time order, plus the very first and last points.
/// The line through them covers exactly the pixels the full series would.
pub fn decimate_columns(
    points: &[(f64, f64)],
    x_range: (f64, f64),
    columns: usize,
) -> Vec<(f64, f64)> {
    if points.len() <= 2 * columns.max(1) + 2 {
        return points.to_vec();
    }
    let mut out = Vec::with_capacity(2 * columns + 2);
    out.push(points[0]);
    let mut i = 0;
    while i < points.len() {
        let c = column(points[i].0, x_range, columns);
        let (mut lo, mut hi) = (i, i);
        let mut j = i;
        while j < points.len() && column(points[j].0, x_range, columns) == c {
            if points[j].1 < points[lo].1 {
                lo = j;
            }
            if points[j].1 > points[hi].1 {
                hi = j;
            }
            j += 1;
        }
        let (first, second) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(points[first]);
        if second != first {
            out.push(points[second]);
        }
        i = j;
    }
    out.push(points[points.len() - 1]);
    out
}

/// The closed outline of a band: each column's largest value left to right, then its smallest
/// right to left.
fn band_envelope(points: &[(f64, f64)], x_range: (f64, f64), columns: usize) -> Vec<(f64, f64)> {
    let mut upper: Vec<(f64, f64)> = Vec::new();
    let mut lower: Vec<(f64, f64)> = Vec::new();
    let mut last_column = None;
    for &(x, y) in points {
        let c = column(x, x_range, columns);
        if last_column == Some(c) {
            if let (Some(u), Some(l)) = (upper.last_mut(), lower.last_mut()) {
                u.1 = u.1.max(y);
                l.1 = l.1.min(y);
            }
        } else {
            upper.push((x, y));
            lower.push((x, y));
            last_column = Some(c);
        }
    }
    upper.extend(lower.into_iter().rev());
    upper
}

/// An x–y path without the points closer than `step` to the last one kept (the end kept).
fn thin_path(points: &[(f64, f64)], step: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for &p in points {
        match out.last() {
            Some(&q) if (p.0 - q.0).hypot(p.1 - q.1) < step => {}
            _ => out.push(p),
        }
    }
    if let (Some(&last), Some(&kept)) = (points.last(), out.last())
        && last != kept
    {
        out.push(last);
    }
    out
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

    #[test]
    fn decimation_keeps_every_columns_extremes_in_time_order() {
        // 10 000 samples of a slow sine with one-sample spikes: 100 columns.
        let mut points: Vec<(f64, f64)> = (0..10_000)
            .map(|i| {
                let t = f64::from(i) * 1e-3;
                (t, t.sin())
            })
            .collect();
        points[1234].1 = 50.0;
        points[8765].1 = -40.0;
        let kept = decimate_columns(&points, (0.0, 10.0), 100);
        assert!(kept.len() <= 202, "{}", kept.len());
        assert!(kept.windows(2).all(|w| w[0].0 <= w[1].0), "time order");
        assert!(kept.contains(&points[1234]) && kept.contains(&points[8765]));
        assert_eq!(kept.first(), points.first());
        assert_eq!(kept.last(), points.last());
        // Every column's min and max survive.
        for c in 0..100 {
            let in_column = |p: &&(f64, f64)| column(p.0, (0.0, 10.0), 100) == c;
            let max = points
                .iter()
                .filter(in_column)
                .map(|p| p.1)
                .fold(f64::MIN, f64::max);
            let kept_max = kept
                .iter()
                .filter(in_column)
                .map(|p| p.1)
                .fold(f64::MIN, f64::max);
            assert_eq!(max, kept_max, "column {c}");
        }
    }

    #[test]
    fn band_envelope_encloses_every_point() {
        let points: Vec<(f64, f64)> = (0..1000)
            .map(|i| (f64::from(i), if i % 2 == 0 { 1.0 } else { -1.0 }))
            .collect();
        let envelope = band_envelope(&points, (0.0, 999.0), 10);
        assert_eq!(envelope.len(), 20);
        assert!(envelope[..10].iter().all(|p| p.1 == 1.0));
        assert!(envelope[10..].iter().all(|p| p.1 == -1.0));
    }

    #[test]
    fn thinned_path_keeps_its_ends_and_its_shape() {
        let points: Vec<(f64, f64)> = (0..=1000)
            .map(|i| {
                let a = f64::from(i) * std::f64::consts::PI / 1000.0;
                (a.cos(), a.sin())
            })
            .collect();
        let thinned = thin_path(&points, 0.01);
        assert!(thinned.len() < 400, "{}", thinned.len());
        assert_eq!(thinned.first(), points.first());
        assert_eq!(thinned.last(), points.last());
        assert!(
            thinned
                .windows(2)
                .all(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) < 0.02)
        );
    }
}
