//! `history --html` in a real browser: a patient with a hostile identifier through a completed
//! and a fault-stopped session; the page is checked as text (self-contained: no script, no
//! external reference, everything escaped), then rendered by headless Chromium, which must lay
//! out every figure with its drawing and show the identifier as text. Where Chromium is missing
//! (CI has only the Rust toolchain) the browser half is SKIPPED with a message; Debian installs
//! it with `apt-get install -y chromium`. `CHROMIUM=/path/to/chromium` picks another binary.

mod store_common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use store_common::*;

/// The browser: $CHROMIUM, else the first of the usual names on PATH.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("CHROMIUM") {
        return Some(PathBuf::from(p)).filter(|p| p.exists());
    }
    let path = std::env::var_os("PATH")?;
    [
        "chromium",
        "chromium-browser",
        "google-chrome",
        "google-chrome-stable",
    ]
    .iter()
    .flat_map(|name| std::env::split_paths(&path).map(move |dir| dir.join(name)))
    .find(|p| p.is_file())
}

/// Runs the browser headless on `args`, killed after 90 s; returns its stdout.
fn browse(browser: &Path, args: &[&str]) -> String {
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox", // as root (CI and this machine) Chromium refuses its sandbox
            "--disable-gpu",
            "--no-first-run",
            "--disable-extensions",
            "--hide-scrollbars",
        ])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(90);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{} {args:?} did not finish in 90 s", browser.display());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The page's figures as the browser laid them out, measured from a harness page that loads it
/// in a frame (the page itself carries no script and forbids any).
const HARNESS: &str = r#"<!DOCTYPE html>
<html><body>
<iframe id="page" src="progress.html" style="width:1200px;height:4000px"></iframe>
<pre id="result">not loaded</pre>
<script>
document.getElementById('page').addEventListener('load', () => {
  const d = document.getElementById('page').contentDocument;
  const figures = [...d.querySelectorAll('figure.plot')].map(f => {
    const svg = f.querySelector('svg');
    const r = svg.getBoundingClientRect();
    const style = getComputedStyle(svg);
    return {
      id: f.id,
      width: r.width,
      height: r.height,
      visible: style.display !== 'none' && style.visibility !== 'hidden',
      shapes: svg.querySelectorAll('rect, path, polyline, polygon, line, circle').length,
      texts: [...svg.querySelectorAll('text')].map(t => t.textContent),
    };
  });
  document.getElementById('result').textContent = JSON.stringify({
    figures,
    patient: d.getElementById('patient').textContent,
    title: d.title,
    scripts: d.querySelectorAll('script').length,
    session_rows: d.querySelectorAll('#sessions tr').length,
    stop_rows: d.querySelectorAll('#stops tr').length,
  });
});
</script>
</body></html>
"#;

fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

#[test]
fn the_progress_page_shows_its_figures_in_a_browser() {
    let store = test_store("html");
    let patient = format!(
        "<script>alert(\"pwned\")</script> & 'P' {}",
        unique_patient("html")
    );
    add_patient(&store, &patient, "1.70", "65");
    assert!(short_session(&store, &patient, "one", &[]).status.success());
    assert!(
        short_session(&store, &patient, "two", &["--fault", "motor-fault@5"])
            .status
            .success()
    );
    let page = store.dir.join("progress.html");
    run_ok(&[
        "history",
        "--patient",
        &patient,
        "--db",
        &store.db,
        "--html",
        &page.display().to_string(),
    ]);
    let html = std::fs::read_to_string(&page).unwrap();

    // As text: self-contained, no script, the identifier escaped.
    assert!(
        !html.to_lowercase().contains("<script"),
        "a script in the page"
    );
    assert!(
        html.contains("&lt;script&gt;alert(&quot;pwned&quot;)&lt;/script&gt; &amp; &#39;P&#39;")
    );
    assert!(html.contains("Content-Security-Policy"));
    for reference in [" src=", " href=", "url(", "@import"] {
        assert!(
            !html.contains(reference),
            "external reference {reference:?}"
        );
    }
    assert_eq!(html.matches("<svg").count(), 4);
    for id in ["rom-knee", "rom-hip", "last-angles", "last-forces"] {
        assert!(
            html.contains(&format!("<figure id=\"{id}\"")),
            "no figure {id}"
        );
    }

    let Some(browser) = chromium() else {
        eprintln!(
            "SKIPPED: the browser half of this test: no chromium on PATH (Debian: apt-get \
             install -y chromium; or set CHROMIUM=/path/to/chromium); the page was checked as \
             text only"
        );
        return;
    };
    let harness = store.dir.join("harness.html");
    std::fs::write(&harness, HARNESS).unwrap();
    let dom = browse(
        &browser,
        &[
            "--allow-file-access-from-files",
            "--virtual-time-budget=20000",
            "--dump-dom",
            &format!("file://{}", harness.display()),
        ],
    );
    let start = dom
        .find("<pre id=\"result\">")
        .expect("no result in the DOM")
        + 17;
    let end = start + dom[start..].find("</pre>").unwrap();
    let result: Value = serde_json::from_str(&unescape(&dom[start..end]))
        .unwrap_or_else(|e| panic!("{e}: {}", &dom[start..end]));
    for f in result["figures"].as_array().into_iter().flatten() {
        eprintln!(
            "rendered figure {}: {}×{} px, {} shapes, {} texts",
            f["id"],
            f["width"],
            f["height"],
            f["shapes"],
            f["texts"].as_array().map_or(0, Vec::len)
        );
    }
    eprintln!("rendered patient identifier: {}", result["patient"]);

    assert_eq!(
        result["patient"],
        Value::from(patient.as_str()),
        "the identifier as text"
    );
    assert_eq!(result["scripts"], 0);
    assert!(result["title"].as_str().unwrap().contains(&patient));
    assert_eq!(result["session_rows"], 3); // header + two sessions
    assert_eq!(result["stop_rows"], 2); // header + the motor fault's stop
    let figures = result["figures"].as_array().unwrap();
    let ids: Vec<&str> = figures.iter().map(|f| f["id"].as_str().unwrap()).collect();
    assert_eq!(ids, ["rom-knee", "rom-hip", "last-angles", "last-forces"]);
    for f in figures {
        assert!(f["visible"].as_bool().unwrap(), "{f}");
        assert!(f["width"].as_f64().unwrap() > 400.0, "{f}");
        assert!(f["height"].as_f64().unwrap() > 200.0, "{f}");
        assert!(f["shapes"].as_u64().unwrap() >= 10, "{f}");
        let texts: Vec<&str> = f["texts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_str().unwrap())
            .collect();
        assert!(texts.iter().any(|t| t.contains("session")), "{f}");
    }
    // The ROM charts name both sessions on their axis.
    let axis: Vec<&str> = figures[0]["texts"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t.as_str().map(str::trim))
        .filter(|t| t.starts_with('#'))
        .collect();
    assert_eq!(axis.len(), 2, "{axis:?}");

    // A picture for a person to look at.
    let png = store.dir.join("progress.png");
    browse(
        &browser,
        &[
            "--window-size=1200,4000",
            &format!("--screenshot={}", png.display()),
            &format!("file://{}", page.display()),
        ],
    );
    let size = std::fs::metadata(&png).map(|m| m.len()).unwrap_or(0);
    assert!(
        size > 50_000,
        "screenshot {} of {size} bytes",
        png.display()
    );
    eprintln!("screenshot: {}", png.display());
}
