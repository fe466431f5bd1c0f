//! `history --html`: one self-contained page of a patient's progress for the therapist: the
//! range of motion over sessions against the range prescribed (hip and knee), the stop events,
//! a table of every session, the refused set-ups, and the last session's plots, all as inline
//! SVG drawn from the store (so an interrupted session's plots show what was recorded). No
//! script, no external resource: a Content-Security-Policy forbids both, so the page opens the
//! same offline, from a mail attachment or a USB stick. Every string from the store is
//! HTML-escaped, the patient's identifier first.

use std::fmt::Write as _;

use super::history::{PatientHistory, SessionHistory};
use super::recorder::StoredSample;
use crate::plots::{
    PlotError, RangeBar, RangeProgressChart, Series, TimeSeriesChart, range_progress_svg,
    time_series_svg,
};

/// Text made safe for HTML content and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn number(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "–".into(),
    }
}

fn range(r: [Option<f64>; 2]) -> String {
    match r {
        [Some(lo), Some(hi)] => format!("{lo:.1}–{hi:.1}"),
        _ => "–".into(),
    }
}

fn pair(r: [Option<f64>; 2]) -> Option<[f64; 2]> {
    match r {
        [Some(lo), Some(hi)] => Some([lo, hi]),
        _ => None,
    }
}

/// A figure: the caption escaped, the SVG (ours, from plotters) inline; a figure that cannot
/// be drawn says why instead.
fn figure(out: &mut String, id: &str, caption: &str, svg: Result<String, PlotError>) {
    match svg {
        Ok(svg) => {
            let _ = writeln!(
                out,
                "<figure id=\"{id}\" class=\"plot\">{svg}<figcaption>{}</figcaption></figure>",
                escape(caption)
            );
        }
        Err(e) => {
            let _ = writeln!(
                out,
                "<p class=\"missing\" id=\"{id}\">{}: {}</p>",
                escape(caption),
                escape(&e.to_string())
            );
        }
    }
}

fn rom_chart(history: &PatientHistory, joint: usize) -> RangeProgressChart {
    let name = ["hip", "knee"][joint];
    RangeProgressChart {
        title: format!("{name} flexion over sessions"),
        y_label: format!("{name} flexion (deg)"),
        bars: history
            .sessions
            .iter()
            .map(|s| {
                let (reached, prescribed) = if joint == 0 {
                    (s.rom_reached.hip_deg, s.rom_prescribed.hip_deg)
                } else {
                    (s.rom_reached.knee_deg, s.rom_prescribed.knee_deg)
                };
                RangeBar {
                    label: format!("#{}", s.id),
                    reached: pair(reached),
                    prescribed: pair(prescribed),
                    stopped: s.protective_stops().next().is_some(),
                }
            })
            .collect(),
    }
}

fn last_session_charts(session: &SessionHistory, samples: &[StoredSample]) -> [TimeSeriesChart; 2] {
    let t = |f: &dyn Fn(&StoredSample) -> Option<f64>| -> Vec<(f64, f64)> {
        samples
            .iter()
            .filter_map(|s| f(s).filter(|v| v.is_finite()).map(|v| (s.t_s, v)))
            .collect()
    };
    let title = format!("session #{}: hip and knee flexion", session.id);
    [
        TimeSeriesChart {
            title,
            x_label: "time (s)".into(),
            y_label: "flexion (deg)".into(),
            series: vec![
                Series::new("hip", t(&|s| Some(s.hip_deg))),
                Series::new("knee", t(&|s| Some(s.knee_deg))),
                Series::new("hip (routine)", t(&|s| s.ref_deg.map(|r| r[0]))),
                Series::new("knee (routine)", t(&|s| s.ref_deg.map(|r| r[1]))),
            ],
        },
        TimeSeriesChart {
            title: format!("session #{}: heel force and spring torques", session.id),
            x_label: "time (s)".into(),
            y_label: "force (N), torque (N m)".into(),
            series: vec![
                Series::new("|heel force| (N)", t(&|s| Some(s.heel_force_n))),
                Series::new("spring Q1 (N m)", t(&|s| Some(s.link_torque_nm[0]))),
                Series::new("spring Q2 (N m)", t(&|s| Some(s.link_torque_nm[1]))),
            ],
        },
    ]
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em;max-width:1100px;color:#222}\
table{border-collapse:collapse;margin:1em 0}th,td{border:1px solid #bbb;padding:4px 8px;\
text-align:left;vertical-align:top}th{background:#eee}figure{margin:1em 0}\
figure svg{max-width:100%;height:auto;border:1px solid #ddd}\
.completed{color:#2a7d2a}.stopped,.failed{color:#b22}.interrupted,.running{color:#a60}\
.missing{color:#b22}";

/// The page for `history` (`last_samples`: the stored samples of its last session).
pub fn progress_page(history: &PatientHistory, last_samples: &[StoredSample]) -> String {
    let id = escape(&history.patient);
    let mut out = String::new();
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; \
         style-src 'unsafe-inline'\">\n<title>Progress of patient {id}</title>\n\
         <style>{STYLE}</style>\n</head>\n<body>\n<h1>Progress of patient <span \
         id=\"patient\">{id}</span></h1>\n"
    );
    let n = history.sessions.len();
    let stopped = history
        .sessions
        .iter()
        .filter(|s| s.status == "stopped")
        .count();
    let _ = writeln!(
        out,
        "<p>{n} session{} ({stopped} ended by a protective stop), {} refused set-up{}.</p>",
        if n == 1 { "" } else { "s" },
        history.refusals.len(),
        if history.refusals.len() == 1 { "" } else { "s" }
    );
    if n > 0 {
        out.push_str("<h2>Range of motion over sessions</h2>\n");
        figure(
            &mut out,
            "rom-knee",
            "Knee flexion reached (blue) in each session against the range prescribed (grey)",
            range_progress_svg(&rom_chart(history, 1)),
        );
        figure(
            &mut out,
            "rom-hip",
            "Hip flexion reached (blue) in each session against the range prescribed (grey)",
            range_progress_svg(&rom_chart(history, 0)),
        );
    }

    out.push_str("<h2>Stops</h2>\n");
    let stops: Vec<(&SessionHistory, _)> = history
        .sessions
        .iter()
        .flat_map(|s| s.protective_stops().map(move |e| (s, e)))
        .collect();
    if stops.is_empty() {
        out.push_str("<p id=\"stops\">No protective stop in any session.</p>\n");
    } else {
        out.push_str(
            "<table id=\"stops\"><tr><th>session</th><th>started</th><th>t (s)</th>\
             <th>cause</th></tr>\n",
        );
        for (s, e) in stops {
            let _ = writeln!(
                out,
                "<tr><td>#{}</td><td>{}</td><td>{:.3}</td><td>{}</td></tr>",
                s.id,
                escape(&s.started),
                e.t,
                escape(&e.cause)
            );
        }
        out.push_str("</table>\n");
    }

    out.push_str("<h2>Sessions</h2>\n");
    if n == 0 {
        out.push_str("<p>No session recorded.</p>\n");
    } else {
        out.push_str(
            "<table id=\"sessions\"><tr><th>#</th><th>started</th><th>routine</th>\
             <th>speed (°/min)</th><th>reps</th><th>hip reached (°)</th><th>knee reached (°)</th>\
             <th>prescribed hip / knee (°)</th><th>peak heel force (N)</th><th>status</th>\
             <th>cause</th><th>events</th></tr>\n",
        );
        for s in &history.sessions {
            let reps = match (s.warm_up_cycles, s.repetitions) {
                (Some(w), Some(r)) => format!("{w} + {r}"),
                _ => "–".into(),
            };
            let _ = writeln!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
                 <td>{}</td><td>{} / {}</td><td>{}</td><td class=\"{}\">{}</td><td>{}</td>\
                 <td>{}</td></tr>",
                s.id,
                escape(&s.started),
                escape(&s.routine),
                number(s.speed_deg_per_min, 0),
                reps,
                range(s.rom_reached.hip_deg),
                range(s.rom_reached.knee_deg),
                range(s.rom_prescribed.hip_deg),
                range(s.rom_prescribed.knee_deg),
                number(s.peak_foot_force_n, 0),
                escape(&s.status),
                escape(&s.status),
                escape(s.cause.as_deref().unwrap_or("")),
                s.events.len()
            );
        }
        out.push_str("</table>\n");
    }

    if !history.refusals.is_empty() {
        out.push_str(
            "<h2>Refused set-ups</h2>\n<table id=\"refusals\"><tr><th>when</th>\
             <th>routine</th><th>why</th></tr>\n",
        );
        for r in &history.refusals {
            let _ = writeln!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
                escape(&r.at),
                escape(&r.routine),
                escape(&r.reason)
            );
        }
        out.push_str("</table>\n");
    }

    if let Some(last) = history.sessions.last() {
        let _ = writeln!(
            out,
            "<h2>Last session (#{}, {}, {})</h2>",
            last.id,
            escape(&last.routine),
            escape(&last.status)
        );
        if last_samples.is_empty() {
            out.push_str("<p class=\"missing\">No samples were recorded in this session.</p>\n");
        } else {
            let [angles, forces] = last_session_charts(last, last_samples);
            figure(
                &mut out,
                "last-angles",
                "Hip and knee flexion of the last session, with the routine's reference",
                time_series_svg(&angles),
            );
            figure(
                &mut out,
                "last-forces",
                "Heel force and spring torques of the last session",
                time_series_svg(&forces),
            );
        }
        if !last.events.is_empty() {
            out.push_str(
                "<table id=\"last-events\"><tr><th>t (s)</th><th>event</th><th>cause</th></tr>\n",
            );
            for e in &last.events {
                let _ = writeln!(
                    out,
                    "<tr><td>{:.3}</td><td>{}</td><td>{}</td></tr>",
                    e.t,
                    escape(&e.kind),
                    escape(&e.cause)
                );
            }
            out.push_str("</table>\n");
        }
    }
    out.push_str("</body>\n</html>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hostile_text_is_escaped() {
        assert_eq!(
            escape("<script>alert('x')</script>&\""),
            "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;&amp;&quot;"
        );
        let page = progress_page(
            &PatientHistory {
                patient: "<img src=x onerror=alert(1)>".into(),
                sessions: Vec::new(),
                refusals: Vec::new(),
            },
            &[],
        );
        assert!(!page.contains("<img"), "{page}");
        assert!(page.contains("&lt;img src=x onerror=alert(1)&gt;"));
    }
}
