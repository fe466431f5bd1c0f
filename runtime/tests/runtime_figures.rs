//! Every SVG figure a `knee-rehab simulate` run writes, rendered to pixels with resvg: each must
//! parse, stay small enough for a browser to open at once (≤ 150 kB) and show its data (enough
//! drawn pixels, and coloured ones: the traces, not just the black axes). Runs the default heel
//! slide (the longest figure data) and a short one ended by a protective stop, whose marker the
//! figures must show.

use std::path::{Path, PathBuf};
use std::process::Command;

use resvg::tiny_skia::{Pixmap, Transform};
use resvg::usvg::{Options, Resolvers, Tree};
use runtime::plots::{DRAWING_SIZE, TIME_SERIES_CHART_HEIGHT};

const FIGURES: [&str; 5] = [
    "joint_angles.svg",
    "hip_knee.svg",
    "torques.svg",
    "heel_force.svg",
    "foot_path.svg",
];
const MAX_BYTES: usize = 150 * 1024;

fn simulate(name: &str, args: &[&str]) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_knee-rehab"))
        .arg("simulate")
        .args(args)
        .args(["--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    // Exit 3 is a session that ended in a protective stop with the leg held, which is the
    // point of the fault run; anything else but success is a failure to simulate.
    assert!(
        matches!(out.status.code(), Some(0) | Some(3)),
        "{name}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    dir
}

/// What a rendered figure's chart shows (its legend, below, left out): drawn (non-white) and
/// coloured (saturated) pixels.
struct Rendered {
    drawn: usize,
    coloured: usize,
    total: usize,
}

fn render(path: &Path, chart_rows: u32) -> Rendered {
    let svg = std::fs::read_to_string(path).unwrap();
    let tree = Tree::from_str(&svg, &Options::default(), &Resolvers::default())
        .unwrap_or_else(|e| panic!("{}: not a valid SVG: {e}", path.display()));
    let size = tree.size().to_int_size();
    let mut pixmap = Pixmap::new(size.width(), size.height()).unwrap();
    resvg::render(&tree, Transform::default(), &mut pixmap.as_mut());
    let chart = (chart_rows.min(size.height()) * size.width()) as usize;
    let mut drawn = 0;
    let mut coloured = 0;
    for p in &pixmap.pixels()[..chart] {
        let (r, g, b) = (
            i32::from(p.red()),
            i32::from(p.green()),
            i32::from(p.blue()),
        );
        if p.alpha() > 0 && r.min(g).min(b) < 245 {
            drawn += 1;
        }
        if r.max(g).max(b) - r.min(g).min(b) > 60 {
            coloured += 1;
        }
    }
    Rendered {
        drawn,
        coloured,
        total: chart,
    }
}

fn check_figures(dir: &Path) -> Vec<String> {
    let mut texts = Vec::new();
    for figure in FIGURES {
        let path = dir.join(figure);
        let bytes = std::fs::metadata(&path).unwrap().len() as usize;
        assert!(bytes <= MAX_BYTES, "{figure}: {bytes} bytes > {MAX_BYTES}");
        let rows = if figure == "foot_path.svg" {
            DRAWING_SIZE
        } else {
            TIME_SERIES_CHART_HEIGHT
        };
        let r = render(&path, rows);
        eprintln!(
            "{figure}: {bytes} bytes, chart {:.2} % drawn, {:.2} % coloured",
            100.0 * r.drawn as f64 / r.total as f64,
            100.0 * r.coloured as f64 / r.total as f64
        );
        // A chart with axes, grid and limit lines but no data has drawn pixels and few
        // coloured ones (two dashed limit lines are about 0.2 %); the traces make far more.
        assert!(
            r.drawn * 100 > 5 * r.total,
            "{figure}: only {} of {} pixels drawn",
            r.drawn,
            r.total
        );
        assert!(
            r.coloured * 1000 > 4 * r.total,
            "{figure}: only {} of {} pixels coloured: no data drawn",
            r.coloured,
            r.total
        );
        texts.push(std::fs::read_to_string(&path).unwrap());
    }
    texts
}

#[test]
fn the_default_heel_slide_figures_render_and_stay_small() {
    let dir = simulate("figures_default", &["--routine", "knee-flexion"]);
    let texts = check_figures(&dir);
    let [_, hip_knee, torques, heel_force, foot_path] = &texts[..] else {
        unreachable!()
    };
    assert!(hip_knee.contains("knee (routine)") && hip_knee.contains("knee ROM max"));
    assert!(hip_knee.contains("routine pause"));
    assert!(torques.contains("drive torque limit") && torques.contains("motor Q1 (min–max)"));
    assert!(
        heel_force.contains("heel force limit 300 N")
            && heel_force.contains("reverse on load 150 N")
    );
    assert!(heel_force.contains("device frame"));
    assert!(
        foot_path.contains("device: links and ground")
            && foot_path.contains("leg: thigh and shank")
    );
}

#[test]
fn a_protective_stop_is_marked_on_every_time_series() {
    let dir = simulate(
        "figures_fault",
        &[
            "--routine",
            "knee-flexion",
            "--knee-max",
            "60",
            "--reps",
            "1",
            "--warm-up",
            "0",
            "--fault",
            "motor-fault@4",
        ],
    );
    let texts = check_figures(&dir);
    for (figure, svg) in FIGURES.iter().zip(&texts).take(4) {
        assert!(svg.contains("protective stop"), "{figure}: no stop marker");
    }
}
