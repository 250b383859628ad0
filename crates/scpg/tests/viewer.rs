//! `viewer.html` and `scpg view` in a real browser: Debian's Chromium, headless (installed by
//! the test command, which sets `SCPG_TEST_BROWSER=1`; without it these tests say so and pass).
//! The page of a real short run is loaded from `file://` and from `scpg view`'s server; the
//! tests read the page's state (`<pre id="scpg-state">`, written after every draw) and a
//! screenshot, and check them against the run's own `timeseries.csv`.

use serde_json::Value;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

fn browser() -> Option<PathBuf> {
    if std::env::var("SCPG_TEST_BROWSER").ok().as_deref() != Some("1") {
        eprintln!(
            "skipped: SCPG_TEST_BROWSER is not 1 (scripts/test.sh installs Chromium and sets it)"
        );
        return None;
    }
    let name = std::env::var("SCPG_CHROMIUM").unwrap_or_else(|_| "chromium".into());
    Some(PathBuf::from(name))
}

/// Chromium headless at 1280 × 720 on `url`, with `extra` arguments; its standard output.
fn chromium(exe: &Path, url: &str, extra: &[&str]) -> Vec<u8> {
    let profile = tempfile::tempdir().unwrap();
    let o = Command::new(exe)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1280,720",
            "--virtual-time-budget=5000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(extra)
        .arg(url)
        .stdin(Stdio::null())
        .output()
        .expect("running chromium");
    assert!(
        o.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o.stdout
}

fn unescape(s: &str) -> String {
    s.replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&")
}

/// The page's state after it drew, from the DOM.
fn state(exe: &Path, url: &str) -> Value {
    let dom = String::from_utf8(chromium(exe, url, &["--dump-dom"])).unwrap();
    let start = dom
        .find("id=\"scpg-state\"")
        .unwrap_or_else(|| panic!("no #scpg-state in the page: {}", &dom[..dom.len().min(400)]));
    let open = start + dom[start..].find('>').unwrap() + 1;
    let close = open + dom[open..].find("</pre>").unwrap();
    let s: Value = serde_json::from_str(&unescape(&dom[open..close]))
        .unwrap_or_else(|e| panic!("{e}: {}", &dom[open..close]));
    assert_eq!(
        s["errors"],
        serde_json::json!([]),
        "errors in the page: {s}"
    );
    s
}

/// A short closed-loop run (S5, 8 s, the spiking CPG at 1000 neurons per ensemble), made once
/// for all tests.
fn run() -> PathBuf {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_scpg"))
            .args(["run", "s5_barrier_adaptive", "--quiet"])
            .args(["--set", "duration_s=8.0"])
            .args([
                "--set",
                "output.animation=false",
                "--set",
                "output.sample_dt_s=0.001",
            ])
            .arg("--out")
            .arg(d.path().join("run"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        d
    })
    .path()
    .join("run")
}

/// The row of `timeseries.csv` nearest to `t` (s), as column name → value.
fn csv_row(dir: &Path, t: f64) -> std::collections::HashMap<String, f64> {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs()))
        .unwrap();
    head.iter().map(|h| h.to_string()).zip(row).collect()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn file_url(dir: &Path, hash: &str) -> String {
    format!("file://{}#{hash}", dir.join("viewer.html").display())
}

/// The data the page carries (`window.SCPG_DATA`), for the times of its samples.
fn page_data(dir: &Path) -> Value {
    let html = std::fs::read_to_string(dir.join("viewer.html")).unwrap();
    let start = html.find("window.SCPG_DATA = ").unwrap() + "window.SCPG_DATA = ".len();
    let end = start + html[start..].find(";</script>").unwrap();
    serde_json::from_str(&html[start..end]).unwrap()
}

fn close(a: f64, b: f64) -> bool {
    // the page's values are rounded to 5 significant digits
    (a - b).abs() <= 1e-4 * b.abs().max(1e-2)
}

#[test]
fn scrubbing_shows_the_time_and_the_run_s_values() {
    let Some(exe) = browser() else { return };
    let dir = &run();
    let data = page_data(dir);
    let (t0, dt) = (f(&data["panels"]["t0_s"]), f(&data["panels"]["dt_s"]));
    let (b0, bdt) = (f(&data["body"]["t0_s"]), f(&data["body"]["dt_s"]));
    for t in [2.5, 5.0, 7.25] {
        let s = state(&exe, &file_url(dir, &format!("t={t}")));
        assert!((f(&s["t_s"]) - t).abs() < 1e-9, "{s}");
        assert_eq!(s["time_text"], format!("t = {t:.3} s"), "{s}");
        // The values shown are the run's own at the page's sample nearest to t (the time series
        // has every step here).
        let ts = t0 + dt * f(&s["sample"]);
        assert!((ts - t).abs() <= dt / 2.0 + 1e-9, "sample at {ts} for {t}");
        let row = csv_row(dir, ts);
        assert!((row["t_s"] - ts).abs() < 1e-9);
        let v = &s["values"];
        let mut keys: Vec<String> = vec!["drive_left".into(), "drive_right".into()];
        keys.extend((0..8).map(|j| format!("psi_{j}_rad")));
        keys.extend((0..16).map(|i| format!("x_hat_{i}")));
        for k in &keys {
            assert!(
                close(f(&v[k]), row[k]),
                "{k} at {ts}: {} vs {}",
                v[k],
                row[k]
            );
        }
        // The head: the frame nearest to t, within one frame of swimming of the time series'
        // head (its centre of gravity; the page draws from the segment's origin, ≤ 6 cm apart).
        let tf = b0 + bdt * f(&s["frame"]);
        assert!((tf - t).abs() <= bdt / 2.0 + 1e-9, "frame at {tf} for {t}");
        let row = csv_row(dir, tf);
        for k in ["head_x_m", "head_y_m"] {
            assert!(
                (f(&v[k]) - row[k]).abs() < 0.08,
                "{k} at {tf}: {} vs {}",
                v[k],
                row[k]
            );
        }
    }
}

#[test]
fn the_robot_is_drawn_where_the_trajectory_says() {
    let Some(exe) = browser() else { return };
    let dir = &run();
    let t = 6.0;
    let s = state(&exe, &file_url(dir, &format!("t={t}")));
    let tmp = tempfile::tempdir().unwrap();
    let shot = tmp.path().join("shot.png");
    chromium(
        &exe,
        &file_url(dir, &format!("t={t}")),
        &[&format!("--screenshot={}", shot.display())],
    );
    // SCPG_VIEWER_SHOTS=DIR keeps the screenshot (the README's comes from here).
    if let Ok(keep) = std::env::var("SCPG_VIEWER_SHOTS") {
        std::fs::copy(&shot, Path::new(&keep).join("viewer_s5.png")).unwrap();
    }
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (1280, 720));
    let ch = info.color_type.samples();
    let px = |x: i64, y: i64| -> [u8; 3] {
        let i = (y as usize * info.width as usize + x as usize) * ch;
        [buf[i], buf[i + 1], buf[i + 2]]
    };
    // Not blank: many colours.
    let mut colours = std::collections::HashSet::new();
    for y in (0..720).step_by(7) {
        for x in (0..1280).step_by(7) {
            colours.insert(px(x, y));
        }
    }
    assert!(
        colours.len() > 50,
        "a nearly blank page: {} colours",
        colours.len()
    );
    // The head where the run's own time series puts it, through the page's world-to-canvas map.
    let row = csv_row(dir, t);
    let m = &s["world_to_canvas"];
    let c = &s["canvas"];
    let hx = f(&c["left"]) + f(&m["ox"]) + f(&m["sx"]) * row["head_x_m"];
    let hy = f(&c["top"]) + f(&m["oy"]) + f(&m["sy"]) * row["head_y_m"];
    let reach = (0.15 * f(&m["sx"]).abs()).max(6.0) as i64;
    let robot = |p: [u8; 3]| {
        let near = |q: [u8; 3]| {
            p.iter()
                .zip(q)
                .all(|(a, b)| (*a as i32 - b as i32).abs() <= 40)
        };
        near([20, 20, 20]) || near([31, 119, 180])
    };
    let mut hits = 0;
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            let (x, y) = (hx as i64 + dx, hy as i64 + dy);
            if (0..1280).contains(&x) && (0..720).contains(&y) && robot(px(x, y)) {
                hits += 1;
            }
        }
    }
    assert!(
        hits > 5,
        "no robot pixels within {reach} px of ({hx:.0}, {hy:.0}); state {s}"
    );
    // And the page's own head position agrees with it.
    let head = &s["head_px"];
    assert!(
        (f(&head[0]) - hx).abs() <= reach as f64 && (f(&head[1]) - hy).abs() <= reach as f64,
        "head_px {head} vs the trajectory ({hx:.1}, {hy:.1})"
    );
}

/// GET `path` from `addr` over HTTP/1.1; (status, body).
fn get(addr: &str, path: &str) -> (u16, Vec<u8>) {
    get_as(addr, path, addr)
}

/// GET `path` from `addr` naming the server `host`.
fn get_as(addr: &str, path: &str, host: &str) -> (u16, Vec<u8>) {
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut resp = Vec::new();
    s.read_to_end(&mut resp).unwrap();
    let split = resp.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    let head = String::from_utf8_lossy(&resp[..split]).to_string();
    let status = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    let body = resp[split + 4..].to_vec();
    // Chunked bodies are not expected here (the server sends a length); check it.
    assert!(!head.to_ascii_lowercase().contains("chunked"), "{head}");
    (status, body)
}

#[test]
fn scpg_view_serves_the_same_page_on_loopback_only() {
    let dir = &run();
    let (mut child, addr) = serve(dir);
    let url = format!("http://{addr}/");
    assert!(addr.starts_with("127.0.0.1:"), "{url}");
    let page = std::fs::read(dir.join("viewer.html")).unwrap();
    assert_eq!(get(&addr, "/"), (200, page.clone()));
    assert_eq!(get(&addr, "/viewer.html").1, page);
    let (st, body) = get(&addr, "/files/summary.json");
    assert_eq!(st, 200);
    assert_eq!(body, std::fs::read(dir.join("summary.json")).unwrap());
    assert_eq!(get(&addr, "/files/..%2Fsummary.json").0, 404);
    assert_eq!(get(&addr, "/files/nothing.txt").0, 404);
    // Not reachable on another interface of this machine.
    let port = addr.rsplit(':').next().unwrap();
    if let Some(ip) =
        String::from_utf8_lossy(&Command::new("hostname").arg("-I").output().unwrap().stdout)
            .split_whitespace()
            .find(|ip| !ip.starts_with("127.") && !ip.contains(':'))
    {
        assert!(
            std::net::TcpStream::connect(format!("{ip}:{port}")).is_err(),
            "the server answers on {ip}"
        );
    }
    if let Some(exe) = browser() {
        let s = state(&exe, &format!("{url}#t=4"));
        assert_eq!(s["time_text"], "t = 4.000 s", "{s}");
    }
    let _ = Command::new("kill").arg(child.id().to_string()).status();
    let status = child.wait().unwrap();
    assert!(
        status.success(),
        "scpg view did not stop cleanly on SIGTERM: {status}"
    );
}

/// Start `scpg view DIR --port 0`; the child and its address.
fn serve(dir: &Path) -> (std::process::Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_scpg"))
        .arg("view")
        .arg(dir)
        .args(["--port", "0"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("{line}"));
    let addr = url
        .trim_start_matches("http://")
        .trim_end_matches('/')
        .to_string();
    (child, addr)
}

/// A summary is data: names it lists that leave the folder (absolute, `..`, a symbolic link
/// out) are not served, and a request naming another host (DNS rebinding) is refused.
#[test]
fn scpg_view_serves_nothing_outside_the_run_folder() {
    let run = &run();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("copy");
    std::fs::create_dir(&dir).unwrap();
    std::fs::copy(run.join("viewer.html"), dir.join("viewer.html")).unwrap();
    std::fs::write(tmp.path().join("secret.txt"), "secret").unwrap();
    std::os::unix::fs::symlink(tmp.path().join("secret.txt"), dir.join("link.txt")).unwrap();
    let secret = tmp.path().join("secret.txt").display().to_string();
    let summary = serde_json::json!({
        "files": ["viewer.html", "summary.json", secret, "../secret.txt", "link.txt"]
    });
    std::fs::write(dir.join("summary.json"), summary.to_string()).unwrap();
    let (mut child, addr) = serve(&dir);
    assert_eq!(get(&addr, "/files/summary.json").0, 200);
    let abs = secret.replace('/', "%2F");
    for path in [
        format!("/files/{abs}"),
        "/files/..%2Fsecret.txt".to_string(),
        "/files/link.txt".to_string(),
    ] {
        let (st, body) = get(&addr, &path);
        assert_eq!(st, 404, "{path}: {}", String::from_utf8_lossy(&body));
    }
    let port = addr.rsplit(':').next().unwrap();
    assert_eq!(get_as(&addr, "/", &format!("localhost:{port}")).0, 200);
    assert_eq!(
        get_as(&addr, "/", &format!("attacker.example:{port}")).0,
        403
    );
    let _ = Command::new("kill").arg(child.id().to_string()).status();
    child.wait().unwrap();
}

#[test]
fn scpg_view_refuses_a_folder_without_a_viewer() {
    let tmp = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_scpg"))
        .arg("view")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("is not a run folder"), "{e}");
}
