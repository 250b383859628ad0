//! `scpg live`: the real server (the `scpg` binary) driven over its WebSocket with an
//! independent client (tungstenite), and in a real headless Chromium through the DevTools
//! protocol (with `SCPG_TEST_BROWSER=1`, set by the test command; without it the browser test
//! says so and passes). What is checked: the protocol (hello, ≥ 30 state messages per second,
//! acks), malformed commands answered with an error while the server and the run go on,
//! every value bounded to the scenario's ranges, loopback only, the pacing (simulated time
//! against the wall clock), reset, and that stop writes an ordinary run folder of what was
//! simulated with the summary marked live. In the browser the page's own controls change the
//! drive asymmetry and the streamed turn rate changes sign.

use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tungstenite::{stream::MaybeTlsStream, Message, WebSocket};

type Socket = WebSocket<MaybeTlsStream<TcpStream>>;

/// The tests of this file one at a time: each paces a loop against the wall clock, and two at
/// once on a 2-core machine would measure each other.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A child process killed when the test ends (a failed test leaves no server running).
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `scpg live` on a free port into `out`; the server and the page's URL.
fn start(scenario: &str, args: &[&str], out: &Path) -> (Server, String) {
    start_in(scenario, args, out, None)
}

/// [`start`], with the decoder cache in `cache` when given.
fn start_in(scenario: &str, args: &[&str], out: &Path, cache: Option<&Path>) -> (Server, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_scpg"));
    if let Some(c) = cache {
        cmd.env("SCPG_DECODER_CACHE_DIR", c);
    }
    let mut server = Server(
        cmd.args(["live", scenario, "--port", "0", "--out"])
            .arg(out)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    let mut line = String::new();
    BufReader::new(server.0.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .to_string();
    (server, url)
}

/// The server's address `127.0.0.1:<port>` of its URL.
fn addr(url: &str) -> String {
    url.trim_start_matches("http://")
        .trim_end_matches('/')
        .to_string()
}

fn connect(url: &str) -> Socket {
    let (ws, _) = tungstenite::connect(format!("ws://{}/ws", addr(url))).unwrap();
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    }
    ws
}

fn recv(ws: &mut Socket) -> Value {
    loop {
        match ws.read().unwrap() {
            Message::Text(t) => return serde_json::from_str(t.as_str()).unwrap(),
            Message::Close(c) => panic!("socket closed: {c:?}"),
            _ => {}
        }
    }
}

/// The next message of type `ty` (others are skipped); panics after 60 s.
fn next(ws: &mut Socket, ty: &str) -> Value {
    let t0 = Instant::now();
    loop {
        let m = recv(ws);
        if m["type"] == ty {
            return m;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "no {ty} message");
    }
}

fn send(ws: &mut Socket, v: &Value) {
    ws.send(Message::Text(v.to_string().into())).unwrap();
}

/// The reply to the command just sent: its `ack` or an `error` (state messages skipped).
fn reply(ws: &mut Socket) -> Value {
    loop {
        let m = recv(ws);
        if m["type"] == "ack" || m["type"] == "error" {
            return m;
        }
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Wait for the server to exit (at most 120 s); its status code.
fn wait(server: &mut Server) -> i32 {
    let t0 = Instant::now();
    loop {
        if let Some(s) = server.0.try_wait().unwrap() {
            return s.code().unwrap_or(-1);
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "scpg live did not exit"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// GET `path` naming the server `host`: the status code.
fn get_status(addr: &str, path: &str, host: &str) -> u16 {
    let mut s = TcpStream::connect(addr).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    text.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// The protocol against the real server: maths CPG + body (cheap), at 2× real time.
#[test]
fn live_streams_bounds_commands_refuses_malformed_ones_and_stop_writes_the_run() {
    let _one = serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let (mut child, url) = start(
        "s2_straight",
        &["--speed", "2", "--set", "cpg.model=maths"],
        &out,
    );
    assert!(url.starts_with("http://127.0.0.1:"), "{url}");
    let a = addr(&url);
    assert_eq!(get_status(&a, "/", &a), 200);
    assert_eq!(get_status(&a, "/", "evil.example:80"), 403);

    let mut ws = connect(&url);
    let hello = next(&mut ws, "hello");
    assert_eq!(hello["format"], "scpg-live-1");
    assert_eq!(hello["data"]["format"], "scpg-viewer-1");
    assert_eq!(hello["data"]["run"]["live"], true);
    let lim = &hello["limits"];
    let (d_lo, d_hi) = (f(&lim["drive"][0]), f(&lim["drive"][1]));
    assert!(d_lo < d_hi, "{lim}");

    // State messages: 40 per wall second (at least 20 here, on a loaded machine: the ≥ 30 of
    // the issue is bench_live's), simulated time at 2x the wall clock.
    let t_wall = Instant::now();
    let first = next(&mut ws, "state");
    let mut n = 0;
    let mut last = first.clone();
    while t_wall.elapsed() < Duration::from_secs(2) {
        last = next(&mut ws, "state");
        n += 1;
    }
    let wall = t_wall.elapsed().as_secs_f64();
    let rate = n as f64 / wall;
    assert!(rate >= 20.0, "{rate:.1} state messages per s");
    let sim = f(&last["status"]["t_s"]) - f(&first["status"]["t_s"]);
    // Not faster than asked (the pacing), and not far behind it on a loaded machine.
    assert!(
        sim / wall <= 2.0 * 1.1 && sim / wall >= 2.0 * 0.5,
        "{sim:.3} s simulated in {wall:.3} s wall at --speed 2"
    );
    let s = &last["samples"];
    assert_eq!(s["x_hat"].as_array().unwrap().len(), 16);
    assert_eq!(
        s["frames"].as_array().unwrap().len(),
        s["n"].as_u64().unwrap() as usize
    );

    // Malformed commands: an error each, naming what is wrong; the server goes on.
    for (bad, says) in [
        ("not json", "JSON"),
        ("[1, 2]", "object"),
        (r#"{"left": 3}"#, "cmd"),
        (r#"{"cmd": "fly"}"#, "unknown command `fly`"),
        (
            r#"{"cmd": "drives", "left": "x", "right": 3}"#,
            "`left` must be a number",
        ),
        (r#"{"cmd": "drives", "left": 3}"#, "`right`"),
        (
            r#"{"cmd": "drives", "left": 3, "right": 3, "up": 1}"#,
            "unknown field `up`",
        ),
        (
            r#"{"cmd": "zone", "min_m": [1], "max_m": [2, 2]}"#,
            "`min_m` must be two",
        ),
        (
            r#"{"cmd": "zone", "min_m": [3, 3], "max_m": [2, 4]}"#,
            "below max_m",
        ),
        (
            r#"{"cmd": "zone", "index": 7, "velocity_mps": [0, 1]}"#,
            "no zone 7",
        ),
        (r#"{"cmd": "remove_zone", "index": 3}"#, "no zone 3"),
        (r#"{"cmd": "controller"}"#, "needs `enabled`"),
    ] {
        ws.send(Message::Text(bad.into())).unwrap();
        let r = reply(&mut ws);
        assert_eq!(r["type"], "error", "{bad} -> {r}");
        let msg = r["message"].as_str().unwrap();
        assert!(msg.contains(says), "{bad} -> {msg}");
    }
    ws.send(Message::Binary(vec![1, 2, 3].into())).unwrap();
    assert_eq!(reply(&mut ws)["type"], "error");
    let huge = format!(r#"{{"cmd": "zone", "name": "{}"}}"#, "z".repeat(20_000));
    ws.send(Message::Text(huge.into())).unwrap();
    assert!(reply(&mut ws)["message"]
        .as_str()
        .unwrap()
        .contains("too long"));

    // Values outside the ranges are bounded, and the ack says which.
    send(
        &mut ws,
        &json!({"cmd": "drives", "left": 99.0, "right": -3.0}),
    );
    let r = reply(&mut ws);
    assert_eq!(r["type"], "ack", "{r}");
    assert_eq!(r["clamped"], json!(["left", "right"]));
    assert_eq!(f(&r["applied"]["left"]), d_hi);
    assert_eq!(f(&r["applied"]["right"]), d_lo);
    send(
        &mut ws,
        &json!({"cmd": "controller", "enabled": true, "target_heading_deg": 4000}),
    );
    let r = reply(&mut ws);
    assert_eq!(r["clamped"], json!(["target_heading_deg"]));
    assert_eq!(f(&r["applied"]["target_heading_deg"]), 3600.0);
    send(
        &mut ws,
        &json!({"cmd": "zone", "min_m": [1.0, -1.0], "max_m": [2.0, 1.0], "velocity_mps": [9.0, 0.1]}),
    );
    let r = reply(&mut ws);
    assert_eq!(r["clamped"], json!(["velocity_mps[0]"]), "{r}");
    assert_eq!(r["applied"]["index"], 0);
    send(
        &mut ws,
        &json!({"cmd": "zone", "index": 0, "min_m": [5.0, -1.0], "max_m": [6.0, 1.0]}),
    );
    assert_eq!(reply(&mut ws)["type"], "ack");
    send(&mut ws, &json!({"cmd": "speed", "value": 100}));
    assert_eq!(f(&reply(&mut ws)["applied"]["value"]), 20.0);
    send(&mut ws, &json!({"cmd": "speed", "value": 2}));
    reply(&mut ws);
    // The status streams what was applied.
    let st = loop {
        let m = next(&mut ws, "state");
        if m["status"]["drives_override"].is_array() {
            break m;
        }
    };
    let status = &st["status"];
    assert_eq!(status["drives_override"], json!([d_hi, d_lo]));
    assert_eq!(status["controller"], true);
    assert_eq!(f(&status["zones"][0]["min_m"][0]), 5.0);
    assert_eq!(f(&status["zones"][0]["velocity_mps"][0]), 5.0);

    // Pause holds simulated time; step advances one sample interval, and then holds again.
    send(&mut ws, &json!({"cmd": "pause"}));
    let t_a = f(&reply(&mut ws)["t_s"]);
    std::thread::sleep(Duration::from_millis(300));
    send(&mut ws, &json!({"cmd": "step"}));
    let r = reply(&mut ws);
    assert_eq!(f(&r["t_s"]), t_a, "paused: {r}");
    let dt = f(&hello["sample_dt_s"]);
    let t_b = loop {
        let m = next(&mut ws, "state");
        if f(&m["status"]["t_s"]) > t_a {
            break f(&m["status"]["t_s"]);
        }
    };
    assert!((t_b - t_a - dt).abs() < 1e-9, "step: {t_a} -> {t_b}");
    std::thread::sleep(Duration::from_millis(300));
    send(&mut ws, &json!({"cmd": "pause"}));
    assert_eq!(
        f(&reply(&mut ws)["t_s"]),
        t_b,
        "still paused after the step"
    );
    send(&mut ws, &json!({"cmd": "play"}));
    reply(&mut ws);

    // Reset: a new hello, time starts again from 0.
    std::thread::sleep(Duration::from_millis(500));
    send(&mut ws, &json!({"cmd": "reset"}));
    assert_eq!(reply(&mut ws)["type"], "ack");
    let h2 = next(&mut ws, "hello");
    assert_eq!(h2["status"]["t_s"], 0.0);
    let st = next(&mut ws, "state");
    assert!(f(&st["status"]["t_s"]) < 0.5, "{}", st["status"]);
    assert!(st["status"]["drives_override"].is_null());

    // Commands after the reset are what the run folder's summary lists.
    send(
        &mut ws,
        &json!({"cmd": "drives", "left": 3.5, "right": 2.5}),
    );
    reply(&mut ws);
    std::thread::sleep(Duration::from_millis(1500));
    send(&mut ws, &json!({"cmd": "stop"}));
    let _ = next(&mut ws, "writing");
    let stopped = next(&mut ws, "stopped");
    assert_eq!(stopped["stop_reason"], "stopped");
    assert_eq!(stopped["complete"], true);
    assert_eq!(wait(&mut child), 0);

    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stop_reason"], "stopped");
    assert_eq!(summary["complete"], true);
    let cmds = summary["live"]["commands"].as_array().unwrap();
    assert_eq!(
        cmds[0]["command"],
        json!({"cmd": "drives", "left": 3.5, "right": 2.5})
    );
    assert_eq!(cmds.last().unwrap()["command"]["cmd"], "stop");
    let simulated = f(&summary["simulated_s"]);
    assert!(simulated > 1.0, "{simulated}");
    // The time series hold every sample of what was simulated since the reset.
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    let every = f(&summary_key(&out, "output", "sample_dt_s"));
    assert!(
        (rows as f64 - simulated / every).abs() <= 1.0,
        "{rows} rows for {simulated} s at {every} s"
    );
    for f in ["viewer.html", "trajectory.png", "robot.gif"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // The commanded drives of the CSV follow the command from its time on.
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (cl, cr) = (col("drive_left"), col("drive_right"));
    let last: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    assert_eq!((last[cl], last[cr]), ("3.5", "2.5"), "{:?}", last);
}

/// A key of the run folder's resolved scenario.
fn summary_key(dir: &Path, table: &str, key: &str) -> Value {
    let text = std::fs::read_to_string(dir.join("scenario.toml")).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    let x = &v[table][key];
    json!(x.as_float().or(x.as_integer().map(|i| i as f64)).unwrap())
}

/// A command line that is refused: bad speed, bad scenario key.
#[test]
fn live_refuses_a_bad_speed_and_a_bad_key() {
    let _one = serial();
    let tmp = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_scpg"))
        .args([
            "live",
            "s2_straight",
            "--port",
            "0",
            "--speed",
            "50",
            "--out",
        ])
        .arg(tmp.path().join("a"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("--speed 50 is out of range (allowed: 0.1 to 20"),
        "{e}"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_scpg"))
        .args(["live", "s2_straight", "--port", "0", "--max-seconds", "0"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("duration_s"), "{e}");
}

// ---- in a real browser, through the DevTools protocol ----

fn browser() -> Option<PathBuf> {
    if std::env::var("SCPG_TEST_BROWSER").ok().as_deref() != Some("1") {
        eprintln!(
            "skipped: SCPG_TEST_BROWSER is not 1 (scripts/test.sh installs Chromium and sets it)"
        );
        return None;
    }
    Some(PathBuf::from(
        std::env::var("SCPG_CHROMIUM").unwrap_or_else(|_| "chromium".into()),
    ))
}

/// A headless Chromium on `url` with the DevTools protocol on a free port, and a session on
/// the page.
struct Browser {
    _child: Server,
    _profile: tempfile::TempDir,
    ws: Socket,
    id: u64,
}

impl Browser {
    fn open(exe: &Path, url: &str) -> Browser {
        let profile = tempfile::tempdir().unwrap();
        let child = Server(
            Command::new(exe)
                .args([
                    "--headless",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--hide-scrollbars",
                    "--window-size=1280,720",
                    "--remote-debugging-port=0",
                ])
                .arg(format!("--user-data-dir={}", profile.path().display()))
                .arg(url)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        );
        // Chromium writes its DevTools port into the profile.
        let port_file = profile.path().join("DevToolsActivePort");
        let t0 = Instant::now();
        let port = loop {
            if let Ok(t) = std::fs::read_to_string(&port_file) {
                if let Some(p) = t.lines().next().and_then(|l| l.trim().parse::<u16>().ok()) {
                    break p;
                }
            }
            assert!(t0.elapsed() < Duration::from_secs(30), "no DevTools port");
            std::thread::sleep(Duration::from_millis(50));
        };
        let target = loop {
            let list = devtools_targets(port);
            let page = list
                .as_array()
                .and_then(|a| {
                    a.iter().find(|t| {
                        t["type"] == "page" && t["url"].as_str().is_some_and(|u| u.starts_with(url))
                    })
                })
                .cloned();
            if let Some(p) = page {
                break p;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "no page target: {list}"
            );
            std::thread::sleep(Duration::from_millis(100));
        };
        let (ws, _) =
            tungstenite::connect(target["webSocketDebuggerUrl"].as_str().unwrap()).unwrap();
        Browser {
            _child: child,
            _profile: profile,
            ws,
            id: 0,
        }
    }

    /// A DevTools method call; its result.
    fn call(&mut self, method: &str, params: Value) -> Value {
        self.id += 1;
        let id = self.id;
        send(
            &mut self.ws,
            &json!({"id": id, "method": method, "params": params}),
        );
        loop {
            let m = recv(&mut self.ws);
            if m["id"] == id {
                assert!(m["error"].is_null(), "{method}: {m}");
                return m["result"].clone();
            }
        }
    }

    /// Evaluate `expr` in the page; its value.
    fn eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true}),
        );
        assert!(r["exceptionDetails"].is_null(), "{expr}: {r}");
        r["result"]["value"].clone()
    }

    /// The page's live status, once `cond` holds for it (polled every 100 ms, at most `max_s`).
    fn wait_status(&mut self, max_s: f64, what: &str, cond: impl Fn(&Value) -> bool) -> Value {
        let t0 = Instant::now();
        loop {
            let s = self.eval("window.SCPG && SCPG.live ? SCPG.live.status() : null");
            if !s.is_null() && cond(&s) {
                return s;
            }
            assert!(
                t0.elapsed().as_secs_f64() < max_s,
                "waiting for {what}: status {s}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// The DevTools targets (`/json/list`) of the browser on `port`. Its HTTP server keeps the
/// connection open: the body is read by its `Content-Length`.
fn devtools_targets(port: u16) -> Value {
    let s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut w = &s;
    write!(
        w,
        "GET /json/list HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n"
    )
    .unwrap();
    let mut r = BufReader::new(&s);
    let mut len = 0;
    loop {
        let mut line = String::new();
        r.read_line(&mut line).unwrap();
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some((k, v)) = line.split_once(':') {
            if k.eq_ignore_ascii_case("content-length") {
                len = v.trim().parse().unwrap();
            }
        }
    }
    let mut body = vec![0; len];
    r.read_exact(&mut body).unwrap();
    serde_json::from_slice(&body).unwrap_or(json!([]))
}

/// The page's status once the streamed turn rate has had the sign of `want` (and at least
/// 1 deg/s) for 1.5 s of simulated time, counted from 2 s (the turn rate's span) after
/// `from_s`, the simulated time of the command.
fn settled_sign(b: &mut Browser, max_s: f64, want: f64, from_s: f64) -> Value {
    let mut since: Option<f64> = None;
    let t0 = Instant::now();
    loop {
        let s = b.eval("SCPG.live.status()");
        let (t, rate) = (s["t_s"].as_f64(), s["turn_rate_deg_s"].as_f64());
        if let (Some(t), Some(rate)) = (t, rate) {
            if t < from_s + 2.0 {
                // the turn rate still spans the time before the command
            } else if rate * want > 1.0 {
                let start = *since.get_or_insert(t);
                if t - start >= 1.5 {
                    return s;
                }
            } else {
                since = None;
            }
        }
        assert!(
            t0.elapsed().as_secs_f64() < max_s,
            "the turn rate did not settle to sign {want}: {s}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// In Chromium: the page's drive sliders (through its controls) make the robot turn one way
/// and then the other, and the streamed turn rate changes sign; stop in the page writes the
/// run folder. Spiking CPG at 500 neurons per ensemble, 2× real time.
#[test]
fn in_the_browser_the_drive_sliders_reverse_the_turn() {
    let Some(exe) = browser() else { return };
    let _one = serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let (mut child, url) = start(
        "s2_straight",
        &["--speed", "2", "--set", "cpg.neurons_per_ensemble=500"],
        &out,
    );
    let mut b = Browser::open(&exe, &url);
    b.wait_status(60.0, "connected and streaming", |s| {
        s["connected"] == true && s["samples"].as_u64().unwrap_or(0) > 50
    });
    // Anticlockwise with the left drive above the right (S3's last phase), clockwise after.
    b.eval("SCPG.live.setController(false, 0)");
    let t_s = |b: &mut Browser| f(&b.eval("SCPG.live.status()")["t_s"]);
    let t_cmd = t_s(&mut b);
    b.eval("SCPG.live.setDrives(4.5, 1.5)");
    let s = settled_sign(&mut b, 60.0, 1.0, t_cmd);
    assert_eq!(s["drives_override"], json!([4.5, 1.5]), "{s}");
    let t_cmd = t_s(&mut b);
    b.eval("SCPG.live.setDrives(1.5, 4.5)");
    let s = settled_sign(&mut b, 60.0, -1.0, t_cmd);
    assert_eq!(s["drives_override"], json!([1.5, 4.5]), "{s}");
    // 40 are sent per s; a loaded machine's headless Chromium may take fewer.
    assert!(f(&s["updates_per_s"]) >= 15.0, "{s}");
    assert_eq!(s["errors"], json!([]), "{s}");
    let errors = b.eval("window.SCPG_ERRORS");
    assert_eq!(errors, json!([]), "JS errors");
    // SCPG_VIEWER_SHOTS=DIR keeps a screenshot of the live page (the README's).
    if let Ok(keep) = std::env::var("SCPG_VIEWER_SHOTS") {
        let shot = b.call("Page.captureScreenshot", json!({"format": "png"}));
        let bytes = base64::Engine::decode(
            &base64::engine::general_purpose::STANDARD,
            shot["data"].as_str().unwrap(),
        )
        .unwrap();
        std::fs::write(Path::new(&keep).join("live_s2.png"), bytes).unwrap();
    }
    // Reset in the page: the run starts over from t = 0 with the schedule's drives.
    b.eval("SCPG.live.click('live-reset')");
    let s = b.wait_status(60.0, "the reset", |s| {
        s["t_s"].as_f64().is_some_and(|t| t < 1.0) && s["drives_override"].is_null()
    });
    assert_eq!(s["errors"], json!([]), "{s}");
    b.eval("SCPG.live.click('live-stop')");
    let s = b.wait_status(60.0, "stopped", |s| s["stopped"].is_string());
    assert!(s["stopped"].as_str().unwrap().ends_with("run"), "{s}");
    assert_eq!(wait(&mut child), 0);
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stop_reason"], "stopped");
    let cmds: Vec<&Value> = summary["live"]["commands"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["command"]["cmd"] == "drives")
        .collect();
    assert!(
        cmds.is_empty(),
        "the log starts over at the reset: {cmds:?}"
    );
}

/// Ctrl-C (SIGINT) while the brain is being built and a page request waits for it: the server
/// answers the request, writes the (empty) run folder and exits with 130, it does not hang.
#[test]
fn ctrl_c_during_the_build_with_a_page_waiting_ends_the_server() {
    let _one = serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    // A large spiking brain with an empty decoder cache: its build takes seconds.
    let cache = tmp.path().join("cache");
    let (mut server, url) = start_in(
        "s2_straight",
        &["--set", "cpg.neurons_per_ensemble=3000"],
        &out,
        Some(&cache),
    );
    let a = addr(&url);
    let waiting = std::thread::spawn(move || get_status(&a, "/", &a));
    std::thread::sleep(Duration::from_millis(300));
    let pid = server.0.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let t0 = Instant::now();
    assert_eq!(wait(&mut server), 130);
    assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", t0.elapsed());
    assert_eq!(waiting.join().unwrap(), 503);
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stop_reason"], "interrupted");
}
