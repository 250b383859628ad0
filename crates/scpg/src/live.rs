//! `scpg live [SCENARIO]`: the closed loop run paced to the wall clock (× `--speed`), streamed to
//! the viewer page over a WebSocket and steered from it (docs/viewer.md, "Live"; protocol
//! `scpg-live-1`).
//!
//! Two threads: the loop runs on a thread of its own ([`crate::app::execute_live`] with a
//! `Driver`, which sees every step, applies the page's commands between steps and sleeps to
//! keep simulated time at `speed` × wall time); the calling thread runs the server (axum on
//! 127.0.0.1 only, a Tokio runtime on that one thread). They meet in a `Hub`: commands go to
//! the loop through a channel (each with its connection's reply channel, for `ack` and
//! `error`), state messages go to every page through a broadcast channel, the latest `hello`
//! and page are kept for pages that connect later. At the user's stop (or Ctrl-C, or
//! `duration_s`) the loop ends, the run folder is written as by `scpg run`, the pages get
//! `writing` and `stopped`, and the server exits.

use crate::app::{self, RunReport};
use crate::scenario::Scenario;
use crate::sim::{
    self, BodyRecord, LiveCommand, LiveControls, LiveDriver, LiveSummary, Progress, RunRecord,
    Steering, StepSink, StopReason,
};
use anyhow::{Context, Result};
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use cpg::{CpgOutput, Drives, Trace};
use serde_json::{json, Map, Value};
use std::collections::VecDeque;
use std::net::{Ipv4Addr, SocketAddr};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};
use swim::{Recording, RobotModel, Sensors, WaterField, WaterZone};
use tokio::sync::{broadcast, mpsc as tmpsc, watch};

/// The protocol's name, in every `hello`.
pub const FORMAT: &str = "scpg-live-1";
/// Interval of the streamed samples (s; rounded to whole steps, at least one).
pub const SAMPLE_DT_S: f64 = 0.01;
/// Wall time between two state messages (s): 40 per second.
pub const STATE_EVERY_S: f64 = 0.025;
/// The pacing a run may ask for (simulated s per wall s).
pub const SPEED_RANGE: [f64; 2] = [0.1, 20.0];
/// The range of the controller's target (deg), as `control.target_heading_deg`'s.
pub const TARGET_HEADING_DEG: [f64; 2] = [-3600.0, 3600.0];
/// The most water zones a live run may add up to (a scenario's own zones are kept).
pub const MAX_ZONES: usize = 16;
/// Bound of each component of a zone's water velocity (m/s), as `water.zones[i].velocity_mps`.
pub const ZONE_VELOCITY_MPS: f64 = 5.0;
/// Bound of each corner coordinate of a zone (m), as `water.zones[i].min_m` / `max_m`.
pub const ZONE_CORNER_M: f64 = 1000.0;
/// The largest command the server reads (bytes); a longer one is answered with an error.
pub const MAX_COMMAND_BYTES: usize = 16 * 1024;
/// The largest WebSocket message taken at all (bytes): well above [`MAX_COMMAND_BYTES`], so a
/// long command gets its error; a larger one closes the connection (the WebSocket library's
/// limit, against memory exhaustion).
const MAX_FRAME_BYTES: usize = 1 << 20;
/// A loop this far behind its pacing (s) stops trying to catch up: the pacing restarts from
/// now, and the achieved real-time factor shows the shortfall.
const MAX_LAG_S: f64 = 0.25;
/// The turn rate is the mean R_z over the last span minus the mean over the span before,
/// over the span (s of simulated time): one span of about a gait period (≈ 1 s) averages the
/// head's undulation out.
const TURN_RATE_SPAN_S: f64 = 1.0;

/// `scpg live`'s settings.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Port on 127.0.0.1 (0: any free port).
    pub port: u16,
    /// Pacing at the start (simulated s per wall s; [`SPEED_RANGE`]).
    pub speed: f64,
}

use crate::viewer::{round5 as r, zone_json};

/// A time (s) to the microsecond: times are not rounded to 5 significant digits, which would
/// lose the sample interval after 100 s.
fn time(t_s: f64) -> Value {
    json!((t_s * 1e6).round() / 1e6)
}

/// A command of the page, parsed and checked for types, before it is bounded.
#[derive(Debug, Clone, PartialEq)]
enum Command {
    Drives {
        left: f64,
        right: f64,
    },
    Schedule,
    Controller {
        enabled: Option<bool>,
        target_deg: Option<f64>,
    },
    Zone {
        index: Option<usize>,
        zone: ZoneFields,
    },
    RemoveZone {
        index: usize,
    },
    Pause,
    Play,
    Speed {
        value: f64,
    },
    Step,
    Reset,
    Stop,
}

/// The fields of a `zone` command (absent ones keep the zone's, or take defaults when adding).
#[derive(Debug, Clone, Default, PartialEq)]
struct ZoneFields {
    name: Option<String>,
    min_m: Option<[f64; 2]>,
    max_m: Option<[f64; 2]>,
    velocity_mps: Option<[f64; 2]>,
}

const COMMANDS: &str =
    "drives, schedule, controller, zone, remove_zone, pause, play, speed, step, reset, stop";

/// The fields each command may have.
fn allowed_fields(cmd: &str) -> &'static [&'static str] {
    match cmd {
        "drives" => &["left", "right"],
        "controller" => &["enabled", "target_heading_deg"],
        "zone" => &["index", "name", "min_m", "max_m", "velocity_mps"],
        "remove_zone" => &["index"],
        "speed" => &["value"],
        _ => &[],
    }
}

/// Parse one text message of the page; the error says what is wrong with it.
fn parse_command(text: &str) -> Result<Command, String> {
    if text.len() > MAX_COMMAND_BYTES {
        return Err(format!(
            "a command of {} bytes is too long (at most {MAX_COMMAND_BYTES})",
            text.len()
        ));
    }
    let v: Value =
        serde_json::from_str(text).map_err(|e| format!("a command must be JSON: {e}"))?;
    let Value::Object(o) = v else {
        return Err(format!(
            "a command must be a JSON object with a `cmd` field (got {})",
            kind(&v)
        ));
    };
    let cmd = match o.get("cmd") {
        Some(Value::String(s)) => s.as_str(),
        Some(other) => {
            return Err(format!(
                "field `cmd` must be a string (got {})",
                kind(other)
            ))
        }
        None => return Err(format!("a command needs a `cmd` field (one of {COMMANDS})")),
    };
    let allowed = allowed_fields(cmd);
    let unknown = o
        .keys()
        .find(|k| *k != "cmd" && !allowed.contains(&k.as_str()));
    // (An unknown command is named as such below, whatever its fields.)
    if let Some(k) = unknown.filter(|_| COMMANDS.split(", ").any(|c| c == cmd)) {
        let allowed = if allowed.is_empty() {
            "none".to_string()
        } else {
            allowed.join(", ")
        };
        return Err(format!(
            "command `{cmd}`: unknown field `{k}` (allowed: {allowed})"
        ));
    }
    let f = Fields { cmd, o: &o };
    Ok(match cmd {
        "drives" => Command::Drives {
            left: f.number("left")?.ok_or_else(|| f.missing("left"))?,
            right: f.number("right")?.ok_or_else(|| f.missing("right"))?,
        },
        "schedule" => Command::Schedule,
        "controller" => {
            let enabled = match o.get("enabled") {
                None => None,
                Some(Value::Bool(b)) => Some(*b),
                Some(other) => {
                    return Err(format!(
                        "command `controller`: field `enabled` must be true or false (got {})",
                        kind(other)
                    ))
                }
            };
            let target_deg = f.number("target_heading_deg")?;
            if enabled.is_none() && target_deg.is_none() {
                return Err(
                    "command `controller` needs `enabled` or `target_heading_deg` (or both)".into(),
                );
            }
            Command::Controller {
                enabled,
                target_deg,
            }
        }
        "zone" => Command::Zone {
            index: f.index("index")?,
            zone: ZoneFields {
                name: match o.get("name") {
                    None => None,
                    Some(Value::String(s)) if s.chars().count() <= 64 => Some(s.clone()),
                    Some(other) => {
                        return Err(format!(
                            "command `zone`: field `name` must be a string of at most 64 \
                             characters (got {})",
                            kind(other)
                        ))
                    }
                },
                min_m: f.pair("min_m")?,
                max_m: f.pair("max_m")?,
                velocity_mps: f.pair("velocity_mps")?,
            },
        },
        "remove_zone" => Command::RemoveZone {
            index: f.index("index")?.ok_or_else(|| f.missing("index"))?,
        },
        "pause" => Command::Pause,
        "play" => Command::Play,
        "speed" => Command::Speed {
            value: f.number("value")?.ok_or_else(|| f.missing("value"))?,
        },
        "step" => Command::Step,
        "reset" => Command::Reset,
        "stop" => Command::Stop,
        other => return Err(format!("unknown command `{other}` (one of {COMMANDS})")),
    })
}

/// What a JSON value is, for error messages (with the value when it is short).
fn kind(v: &Value) -> String {
    let text = v.to_string();
    let name = match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    };
    if text.len() <= 40 {
        format!("{name} {text}")
    } else {
        name.to_string()
    }
}

/// The fields of one command, read with errors that name the command and the field.
struct Fields<'a> {
    cmd: &'a str,
    o: &'a Map<String, Value>,
}

impl Fields<'_> {
    fn missing(&self, field: &str) -> String {
        format!("command `{}` needs the field `{field}`", self.cmd)
    }

    /// A finite number, or `None` when absent.
    fn number(&self, field: &str) -> Result<Option<f64>, String> {
        match self.o.get(field) {
            None => Ok(None),
            Some(Value::Number(n)) => match n.as_f64() {
                Some(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(format!(
                    "command `{}`: field `{field}` must be a finite number (got {n})",
                    self.cmd
                )),
            },
            Some(other) => Err(format!(
                "command `{}`: field `{field}` must be a number (got {})",
                self.cmd,
                kind(other)
            )),
        }
    }

    /// A pair of finite numbers, or `None` when absent.
    fn pair(&self, field: &str) -> Result<Option<[f64; 2]>, String> {
        let Some(v) = self.o.get(field) else {
            return Ok(None);
        };
        let bad = || {
            format!(
                "command `{}`: field `{field}` must be two finite numbers [x, y] (got {})",
                self.cmd,
                kind(v)
            )
        };
        let a = v.as_array().filter(|a| a.len() == 2).ok_or_else(bad)?;
        let x = a[0].as_f64().filter(|x| x.is_finite()).ok_or_else(bad)?;
        let y = a[1].as_f64().filter(|y| y.is_finite()).ok_or_else(bad)?;
        Ok(Some([x, y]))
    }

    /// A zone index (a whole number ≥ 0), or `None` when absent.
    fn index(&self, field: &str) -> Result<Option<usize>, String> {
        match self.o.get(field) {
            None => Ok(None),
            Some(v) => v
                .as_u64()
                .and_then(|i| usize::try_from(i).ok())
                .map(Some)
                .ok_or_else(|| {
                    format!(
                        "command `{}`: field `{field}` must be a zone index, a whole number \
                         from 0 (got {})",
                        self.cmd,
                        kind(v)
                    )
                }),
        }
    }
}

/// `v` brought into [lo, hi]; `clamped` gets `name` when it had to move.
fn bound(v: f64, lo: f64, hi: f64, name: &str, clamped: &mut Vec<String>) -> f64 {
    if v < lo || v > hi {
        clamped.push(name.to_string());
    }
    v.clamp(lo, hi)
}

/// A page's command on its way to the loop, with the channel of that page's replies.
struct Incoming {
    cmd: Command,
    reply: tmpsc::UnboundedSender<String>,
}

/// Where the loop's thread and the server meet.
struct Hub {
    /// Messages for every page: `state`, a reset's `hello`, `writing`, `stopped`.
    events: broadcast::Sender<Arc<str>>,
    /// The latest `hello` (for a page that connects later); `None` until the loop is built.
    hello: watch::Sender<Option<Arc<str>>>,
    /// The page with the latest `hello`'s data inlined; `None` until the loop is built.
    page: watch::Sender<Option<Arc<str>>>,
    /// Commands to the loop.
    commands: mpsc::Sender<Incoming>,
    /// Set when the loop has ended and its folder is written: the server stops.
    done: watch::Sender<bool>,
    /// Pages that have connected so far: the swim starts with the first.
    pages: std::sync::atomic::AtomicUsize,
    /// Set when the loop has ended (the folder is being written): commands are refused.
    ended: AtomicBool,
}

impl Hub {
    fn publish(&self, msg: Value) {
        // No page connected is not an error: the message is for nobody.
        let _ = self.events.send(Arc::from(msg.to_string()));
    }
}

/// The samples since the last state message, as the protocol's `samples` (column-major).
#[derive(Default)]
struct Samples {
    t0_s: f64,
    n: usize,
    x_hat: Vec<Vec<f64>>,
    psi_rad: Vec<Vec<f64>>,
    joint_angle_rad: Vec<Vec<f64>>,
    joint_target_rad: Vec<Vec<f64>>,
    drive_left: Vec<f64>,
    drive_right: Vec<f64>,
    drive_left_scheduled: Vec<f64>,
    drive_right_scheduled: Vec<f64>,
    heading_error_deg: Vec<f64>,
    frames: Vec<Vec<f64>>,
}

fn columns(v: &[Vec<f64>]) -> Value {
    Value::Array(
        v.iter()
            .map(|c| Value::Array(c.iter().map(|&x| r(x)).collect()))
            .collect(),
    )
}

fn row(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|&x| r(x)).collect())
}

impl Samples {
    fn push_columns(cols: &mut Vec<Vec<f64>>, values: &[f64]) {
        if cols.len() != values.len() {
            cols.resize(values.len(), Vec::new());
        }
        for (c, &v) in cols.iter_mut().zip(values) {
            c.push(v);
        }
    }

    fn to_json(&self, dt_s: f64) -> Value {
        json!({
            "t0_s": time(self.t0_s),
            "dt_s": r(dt_s),
            "n": self.n,
            "x_hat": columns(&self.x_hat),
            "psi_rad": columns(&self.psi_rad),
            "joint_angle_rad": columns(&self.joint_angle_rad),
            "joint_target_rad": columns(&self.joint_target_rad),
            "drive_left": row(&self.drive_left),
            "drive_right": row(&self.drive_right),
            "drive_left_scheduled": row(&self.drive_left_scheduled),
            "drive_right_scheduled": row(&self.drive_right_scheduled),
            "heading_error_deg": row(&self.heading_error_deg),
            "frames": Value::Array(self.frames.iter().map(|f| row(f)).collect()),
        })
    }
}

/// A (re)started loop as [`StepSink::start`] saw it: oscillators, joints, the body at t = 0 s.
type Start = (usize, usize, Option<(RobotModel, Sensors)>);

/// The loop's side of a live run: sees every step, applies commands, paces, publishes.
struct Driver {
    scn: Scenario,
    hub: Arc<Hub>,
    rx: mpsc::Receiver<Incoming>,
    /// The run's stop flag (Ctrl-C), watched while paused.
    stop: Arc<AtomicBool>,
    /// The pacing at the (re)start, and now.
    speed0: f64,
    speed: f64,
    paused: bool,
    /// Steps that may still run while paused (a `step` command).
    step_budget: usize,
    /// A sample every this many steps.
    every: usize,
    samples: Samples,
    spikes: Vec<(u32, f64)>,
    /// Simulated time at the start of the next step (s).
    t_s: f64,
    /// The controller's target heading (rad), for the samples' heading error.
    target_rad: f64,
    /// (simulated time (s), R_z (rad)) of the last 2 × [`TURN_RATE_SPAN_S`], for the turn rate.
    yaw: VecDeque<(f64, f64)>,
    /// Pacing anchor: simulated time (s) at this wall instant.
    anchor: (Instant, f64),
    /// (wall instant, simulated time (s)) of the last second's state messages.
    rate: VecDeque<(Instant, f64)>,
    last_state: Instant,
    /// The status the latest state message carried (zones, controller, ...).
    status: Map<String, Value>,
    log: Vec<LiveCommand>,
    /// Whether the next state message must go out whatever the time (after a command).
    urgent: bool,
    /// The water, controller switch and target (deg) as of the latest state (the summary's
    /// `live.final_*`).
    last_settings: (Option<WaterField>, bool, f64),
    /// Pages connected so far (the loop waits for one before its first step; a page that
    /// connects later gets a state at once, also while paused).
    pages_seen: usize,
    /// The loop's start (oscillators, joints, the body at t = 0 s), kept until its `hello` is
    /// sent before the first step (when the brain's neuron count is known).
    starting: Option<Start>,
}

impl Driver {
    fn new(
        scn: &Scenario,
        hub: Arc<Hub>,
        rx: mpsc::Receiver<Incoming>,
        stop: Arc<AtomicBool>,
        speed: f64,
    ) -> Self {
        Driver {
            scn: scn.clone(),
            hub,
            rx,
            stop,
            speed0: speed,
            speed,
            paused: false,
            step_budget: 0,
            every: ((SAMPLE_DT_S / scn.dt_s).round() as usize).max(1),
            samples: Samples::default(),
            spikes: Vec::new(),
            t_s: 0.0,
            target_rad: scn.control.target_heading_deg.to_radians(),
            yaw: VecDeque::new(),
            anchor: (Instant::now(), 0.0),
            rate: VecDeque::new(),
            last_state: Instant::now(),
            status: Map::new(),
            log: Vec::new(),
            urgent: false,
            pages_seen: 0,
            last_settings: (
                scn.body.enabled.then(|| scn.water.clone()),
                scn.control.enabled,
                scn.control.target_heading_deg,
            ),
            starting: None,
        }
    }

    fn sample_dt_s(&self) -> f64 {
        self.every as f64 * self.scn.dt_s
    }

    /// The limits of every command's values (the hello's `limits`).
    fn limits(&self, drive: (f64, f64)) -> Value {
        json!({
            "drive": [r(drive.0), r(drive.1)],
            "target_heading_deg": TARGET_HEADING_DEG,
            "zone_velocity_mps": [-ZONE_VELOCITY_MPS, ZONE_VELOCITY_MPS],
            "zone_corner_m": [-ZONE_CORNER_M, ZONE_CORNER_M],
            "max_zones": MAX_ZONES,
            "speed": SPEED_RANGE,
        })
    }

    /// The viewer data of the run at t = 0 s: no samples, the robot's first pose.
    fn initial_data(
        &self,
        n_osc: usize,
        n_joints: usize,
        body: Option<(&RobotModel, &Sensors)>,
        c: &LiveControls<'_, '_>,
    ) -> Value {
        let params = c.params().clone();
        let rec = RunRecord {
            dt_s: self.sample_dt_s(),
            record_every_steps: self.every,
            trace: Trace::new(self.sample_dt_s(), n_osc, n_joints, 0),
            scheduled: Vec::new(),
            body: body.map(|(model, s)| {
                let mut swim = Recording::new(model, 1);
                swim.record(s);
                BodyRecord {
                    swim,
                    active_targets_rad: s.joint_targets_rad.clone(),
                    averaged_yaw_rad: vec![s.head_yaw_rad],
                    model: model.clone(),
                    shape_time_s: vec![0.0],
                    shape: vec![sim::shape_of(s)],
                }
            }),
            spikes: (self.scn.cpg.model == crate::scenario::CpgModel::Spiking).then(|| {
                sim::SpikeRecord {
                    population: format!(
                        "oscillator {} (first {} neurons)",
                        self.scn.output.raster_oscillator, self.scn.output.raster_neurons
                    ),
                    times_s: vec![Vec::new(); self.scn.output.raster_neurons],
                }
            }),
            params,
        };
        let outcome = sim::RunOutcome {
            record: rec,
            build_s: 0.0,
            run_s: 0.0,
            steps: 0,
            neurons_total: c.neurons_total(),
            backend: sim::CpgBackend::of(&self.scn),
            backend_report: None,
            complete: false,
            stop_reason: StopReason::Running,
        };
        let summary = crate::summary::summarize(&outcome, &self.scn);
        let mut data = crate::viewer::data(&outcome.record, &self.scn, &summary, true);
        if let Some(b) = data["body"].as_object_mut() {
            // The robot swims off the t = 0 bounds: start with 3 m around it (and the zones);
            // the page widens the view as the robot moves.
            if let Some((_, s)) = body {
                let [hx, hy] = s.head_position_m;
                let mut lo = [hx - 3.0, hy - 2.0];
                let mut hi = [hx + 3.0, hy + 2.0];
                for z in &self.scn.water.zones {
                    for j in 0..2 {
                        lo[j] = lo[j].min(z.min_m[j].max(lo[j] - 2.0));
                        hi[j] = hi[j].max(z.max_m[j].min(hi[j] + 2.0));
                    }
                }
                b.insert(
                    "bounds_m".into(),
                    json!([[r(lo[0]), r(lo[1])], [r(hi[0]), r(hi[1])]]),
                );
            }
            b.insert("dt_s".into(), r(self.sample_dt_s()));
        }
        data["panels"]["dt_s"] = r(self.sample_dt_s());
        data["panels"]["t0_s"] = r(self.sample_dt_s());
        data
    }

    /// The loop (re)started: the pages get its `hello` (a reset's as an event), and new pages
    /// get the page and the hello from the hub.
    fn send_hello(&mut self, c: &LiveControls<'_, '_>) {
        let Some((n_osc, n_joints, body)) = self.starting.take() else {
            return;
        };
        let body = body.as_ref().map(|(m, s)| (m, s));
        self.t_s = 0.0;
        self.target_rad = self.scn.control.target_heading_deg.to_radians();
        self.yaw.clear();
        self.samples = Samples::default();
        self.spikes.clear();
        self.re_anchor(0.0);
        self.rate.clear();
        let data = self.initial_data(n_osc, n_joints, body, c);
        let page: Arc<str> = Arc::from(crate::viewer::page(&data));
        let hello = json!({
            "type": "hello",
            "format": FORMAT,
            "data": data,
            "sample_dt_s": r(self.sample_dt_s()),
            "limits": self.limits(c.drive_range()),
            "status": {
                "t_s": 0.0, "paused": self.paused, "speed": r(self.speed),
                "realtime_factor": null, "drives_override": null,
                "controller": self.scn.control.enabled,
                "target_heading_deg": r(self.scn.control.target_heading_deg),
                "heading_deg": null, "turn_rate_deg_s": null,
                "zones": self.scn.water.zones.iter().map(zone_json).collect::<Vec<_>>(),
                "current_mps": self.scn.water.current_mps.map(r),
            },
        });
        let hello: Arc<str> = Arc::from(hello.to_string());
        self.hub.page.send_replace(Some(page));
        self.hub.hello.send_replace(Some(hello.clone()));
        // Pages already connected get it as an event (a reset); new ones from the watch.
        let _ = self.hub.events.send(hello);
    }

    /// The status part of state messages, from the loop's settings now.
    fn read_status(&mut self, c: &LiveControls<'_, '_>) {
        let yaw = c.averaged_yaw_rad();
        let turn = self.turn_rate_deg_s();
        let zones: Vec<Value> = c
            .water()
            .map_or_else(Vec::new, |w| w.zones.iter().map(zone_json).collect());
        let current = c.water().map_or([0.0; 2], |w| w.current_mps);
        self.last_settings = (
            c.water().cloned(),
            c.controller_enabled(),
            c.target_heading_rad().to_degrees(),
        );
        let rtf = match (self.rate.front(), self.rate.back()) {
            (Some(a), Some(b)) if b.0 > a.0 => Some((b.1 - a.1) / (b.0 - a.0).as_secs_f64()),
            _ => None,
        };
        let s = json!({
            "t_s": time(c.time_s()),
            "paused": self.paused,
            "speed": r(self.speed),
            "realtime_factor": rtf.map_or(Value::Null, r),
            "drives_override": c.drives_override().map(|d| json!([r(d.left), r(d.right)])),
            "controller": c.controller_enabled(),
            "target_heading_deg": r(c.target_heading_rad().to_degrees()),
            "heading_deg": r(yaw.to_degrees()),
            "turn_rate_deg_s": turn.map_or(Value::Null, r),
            "zones": zones,
            "current_mps": [r(current[0]), r(current[1])],
        });
        if let Value::Object(m) = s {
            self.status = m;
        }
    }

    /// The turn rate (deg/s, + = anticlockwise): the mean R_z over the last
    /// [`TURN_RATE_SPAN_S`] minus the mean over the span before it, over the span; `None` before
    /// two spans have run.
    fn turn_rate_deg_s(&self) -> Option<f64> {
        let (&(t1, _), &(t0, _)) = (self.yaw.back()?, self.yaw.front()?);
        if t1 - t0 < 2.0 * TURN_RATE_SPAN_S - 1.5 * self.sample_dt_s() {
            return None;
        }
        let mid = t1 - TURN_RATE_SPAN_S;
        let mean = |early: bool| {
            let (sum, n) = self
                .yaw
                .iter()
                .filter(|&&(t, _)| (t <= mid) == early)
                .fold((0.0, 0usize), |(s, n), &(_, y)| (s + y, n + 1));
            sum / n.max(1) as f64
        };
        Some((mean(false) - mean(true)).to_degrees() / TURN_RATE_SPAN_S)
    }

    /// Send a state message with the samples and spikes since the last one.
    fn send_state(&mut self, c: &LiveControls<'_, '_>) {
        let now = Instant::now();
        self.rate.push_back((now, c.time_s()));
        while self
            .rate
            .front()
            .is_some_and(|(w, _)| now.duration_since(*w) > Duration::from_secs(1))
        {
            self.rate.pop_front();
        }
        self.read_status(c);
        let samples = std::mem::take(&mut self.samples);
        let spikes = std::mem::take(&mut self.spikes);
        self.hub.publish(json!({
            "type": "state",
            "status": Value::Object(self.status.clone()),
            "samples": samples.to_json(self.sample_dt_s()),
            "spikes": spikes.iter().map(|&(i, t)| json!([i, time(t)])).collect::<Vec<_>>(),
        }));
        self.last_state = now;
        self.urgent = false;
    }

    /// Re-anchor the pacing at now (after a pause, a speed change, a lag).
    fn re_anchor(&mut self, t_s: f64) {
        self.anchor = (Instant::now(), t_s);
    }

    /// Acknowledge `inc` to its page: the values as applied, the fields bounded, and the
    /// simulated time from which it acts (s).
    fn reply_ack(inc: &Incoming, name: &str, applied: &Value, clamped: &[String], t_s: f64) {
        let msg = json!({"type": "ack", "cmd": name, "t_s": time(t_s), "applied": applied,
                         "clamped": clamped});
        let _ = inc.reply.send(msg.to_string());
    }

    /// Acknowledge and log an applied command.
    fn ack(&mut self, inc: &Incoming, name: &str, applied: Value, clamped: Vec<String>, t_s: f64) {
        Self::reply_ack(inc, name, &applied, &clamped, t_s);
        let mut command = json!({"cmd": name});
        if let (Value::Object(c), Value::Object(a)) = (&mut command, &applied) {
            c.extend(a.clone());
        }
        self.log.push(LiveCommand { t_s, command });
        self.urgent = true;
    }

    fn refuse(inc: &Incoming, message: String) {
        let _ = inc
            .reply
            .send(json!({"type": "error", "message": message}).to_string());
    }

    /// Apply one command between two steps; `Some` when the loop must stop or reset.
    fn apply(&mut self, inc: Incoming, c: &mut LiveControls<'_, '_>) -> Option<Steering> {
        let t = c.time_s();
        let mut clamped = Vec::new();
        match inc.cmd.clone() {
            Command::Drives { left, right } => {
                let (lo, hi) = c.drive_range();
                let d = Drives::new(
                    bound(left, lo, hi, "left", &mut clamped),
                    bound(right, lo, hi, "right", &mut clamped),
                );
                c.set_drives_override(Some(d));
                self.ack(
                    &inc,
                    "drives",
                    json!({"left": d.left, "right": d.right}),
                    clamped,
                    t,
                );
            }
            Command::Schedule => {
                c.set_drives_override(None);
                self.ack(&inc, "schedule", json!({}), clamped, t);
            }
            Command::Controller {
                enabled,
                target_deg,
            } => {
                if let Some(on) = enabled {
                    c.set_controller_enabled(on);
                }
                if let Some(deg) = target_deg {
                    let [lo, hi] = TARGET_HEADING_DEG;
                    let deg = bound(deg, lo, hi, "target_heading_deg", &mut clamped);
                    c.set_target_heading_rad(deg.to_radians());
                    self.target_rad = deg.to_radians();
                }
                let applied = json!({
                    "enabled": c.controller_enabled(),
                    "target_heading_deg": c.target_heading_rad().to_degrees(),
                });
                self.ack(&inc, "controller", applied, clamped, t);
            }
            Command::Zone { index, zone } => match self.zone(c, index, zone, &mut clamped) {
                Ok((i, z)) => {
                    let applied = json!({
                        "index": i, "name": z.name, "min_m": z.min_m, "max_m": z.max_m,
                        "velocity_mps": z.velocity_mps,
                    });
                    self.ack(&inc, "zone", applied, clamped, t);
                }
                Err(e) => Self::refuse(&inc, format!("command `zone`: {e}")),
            },
            Command::RemoveZone { index } => {
                let Some(mut w) = c.water().cloned() else {
                    Self::refuse(
                        &inc,
                        "command `remove_zone`: the isolated CPG has no water".into(),
                    );
                    return None;
                };
                if index >= w.zones.len() {
                    Self::refuse(
                        &inc,
                        format!(
                            "command `remove_zone`: no zone {index} (the water has {} zones)",
                            w.zones.len()
                        ),
                    );
                    return None;
                }
                w.zones.remove(index);
                match c.set_water(w) {
                    Ok(()) => self.ack(&inc, "remove_zone", json!({"index": index}), clamped, t),
                    Err(e) => Self::refuse(&inc, format!("command `remove_zone`: {e}")),
                }
            }
            Command::Pause => {
                self.paused = true;
                self.step_budget = 0;
                self.ack(&inc, "pause", json!({}), clamped, t);
            }
            Command::Play => {
                self.paused = false;
                self.re_anchor(t);
                self.ack(&inc, "play", json!({}), clamped, t);
            }
            Command::Speed { value } => {
                self.speed = bound(value, SPEED_RANGE[0], SPEED_RANGE[1], "value", &mut clamped);
                self.re_anchor(t);
                self.ack(&inc, "speed", json!({"value": self.speed}), clamped, t);
            }
            Command::Step => {
                if self.paused {
                    self.step_budget += self.every;
                }
                self.ack(&inc, "step", json!({"paused": self.paused}), clamped, t);
            }
            Command::Reset => {
                // Not logged: the log starts over with the run.
                Self::reply_ack(&inc, "reset", &json!({}), &[], t);
                return Some(Steering::Reset);
            }
            Command::Stop => {
                self.ack(&inc, "stop", json!({}), clamped, t);
                return Some(Steering::Stop);
            }
        }
        None
    }

    /// Add (no index) or change zone `index` of the water; returns the zone's index and value.
    fn zone(
        &self,
        c: &mut LiveControls<'_, '_>,
        index: Option<usize>,
        f: ZoneFields,
        clamped: &mut Vec<String>,
    ) -> Result<(usize, WaterZone), String> {
        let mut w: WaterField = c
            .water()
            .cloned()
            .ok_or("the isolated CPG (body.enabled = false) has no water")?;
        let (i, mut z) = match index {
            Some(i) if i < w.zones.len() => (i, w.zones[i].clone()),
            Some(i) => {
                return Err(format!(
                    "no zone {i} to change (the water has {} zones; leave `index` out to add one)",
                    w.zones.len()
                ))
            }
            None if w.zones.len() >= MAX_ZONES => {
                return Err(format!("at most {MAX_ZONES} zones"));
            }
            None => {
                let (Some(min_m), Some(max_m)) = (f.min_m, f.max_m) else {
                    return Err("a new zone needs `min_m` and `max_m`".into());
                };
                let i = w.zones.len();
                w.zones.push(WaterZone {
                    name: format!("zone {i} (live)"),
                    min_m,
                    max_m,
                    velocity_mps: [0.0, 0.0],
                });
                (i, w.zones[i].clone())
            }
        };
        if let Some(n) = f.name {
            z.name = n;
        }
        let corner = |p: [f64; 2], name: &str, clamped: &mut Vec<String>| {
            [
                bound(
                    p[0],
                    -ZONE_CORNER_M,
                    ZONE_CORNER_M,
                    &format!("{name}[0]"),
                    clamped,
                ),
                bound(
                    p[1],
                    -ZONE_CORNER_M,
                    ZONE_CORNER_M,
                    &format!("{name}[1]"),
                    clamped,
                ),
            ]
        };
        if let Some(p) = f.min_m {
            z.min_m = corner(p, "min_m", clamped);
        }
        if let Some(p) = f.max_m {
            z.max_m = corner(p, "max_m", clamped);
        }
        if let Some(v) = f.velocity_mps {
            let (lo, hi) = (-ZONE_VELOCITY_MPS, ZONE_VELOCITY_MPS);
            z.velocity_mps = [
                bound(v[0], lo, hi, "velocity_mps[0]", clamped),
                bound(v[1], lo, hi, "velocity_mps[1]", clamped),
            ];
        }
        if !(z.min_m[0] < z.max_m[0] && z.min_m[1] < z.max_m[1]) {
            return Err(format!(
                "min_m {:?} must be below max_m {:?} in x and in y",
                z.min_m, z.max_m
            ));
        }
        w.zones[i] = z.clone();
        c.set_water(w)?;
        Ok((i, z))
    }
}

impl StepSink for Driver {
    fn start(&mut self, n_osc: usize, n_joints: usize, body: Option<(&RobotModel, &Sensors)>) {
        self.starting = Some((n_osc, n_joints, body.map(|(m, s)| (m.clone(), s.clone()))));
    }

    fn step(
        &mut self,
        k: usize,
        out: &CpgOutput,
        drives: Drives,
        scheduled: Drives,
        body: Option<(&Sensors, f64)>,
    ) {
        if !(k + 1).is_multiple_of(self.every) {
            return;
        }
        let t = (k + 1) as f64 * self.scn.dt_s;
        let s = &mut self.samples;
        if s.n == 0 {
            s.t0_s = t;
        }
        s.n += 1;
        Samples::push_columns(&mut s.x_hat, &out.x_hat);
        Samples::push_columns(&mut s.psi_rad, &out.psi_rad);
        s.drive_left.push(drives.left);
        s.drive_right.push(drives.right);
        s.drive_left_scheduled.push(scheduled.left);
        s.drive_right_scheduled.push(scheduled.right);
        if let Some((sensors, yaw)) = body {
            Samples::push_columns(&mut s.joint_angle_rad, &sensors.joint_angles_rad);
            Samples::push_columns(&mut s.joint_target_rad, &sensors.joint_targets_rad);
            s.heading_error_deg
                .push((yaw - self.target_rad).to_degrees());
            s.frames.push(
                sim::shape_of(sensors)
                    .iter()
                    .flat_map(|p| [p[0], p[1], p[2]])
                    .collect(),
            );
            self.yaw.push_back((t, yaw));
            while self
                .yaw
                .front()
                .is_some_and(|&(t0, _)| t - t0 > 2.0 * TURN_RATE_SPAN_S - 1e-9)
            {
                self.yaw.pop_front();
            }
        }
    }

    /// A reset: the run starts over, running (not paused), at the speed now in effect (the
    /// summary's `live.speed`), with an empty command log.
    fn restart(&mut self) {
        self.speed0 = self.speed;
        self.log.clear();
        self.paused = false;
        self.step_budget = 0;
    }
}

impl LiveDriver for Driver {
    fn before_step(&mut self, c: &mut LiveControls<'_, '_>) -> Steering {
        self.t_s = c.time_s();
        self.send_hello(c);
        // The swim starts when the first page is there to see it (or at Ctrl-C, to end).
        while self.pages_seen == 0 {
            if self.hub.pages.load(Ordering::Relaxed) > 0 {
                self.re_anchor(self.t_s);
                break;
            } else if self.stop.load(Ordering::Relaxed) {
                return Steering::Continue;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        loop {
            let pages = self.hub.pages.load(Ordering::Relaxed);
            if pages != self.pages_seen {
                self.pages_seen = pages;
                self.urgent = true;
            }
            while let Ok(inc) = self.rx.try_recv() {
                if let Some(s) = self.apply(inc, c) {
                    self.send_state(c);
                    return s;
                }
            }
            if !self.paused || self.step_budget > 0 {
                break;
            }
            // Paused: one state message per command, commands waited for.
            if self.urgent {
                self.send_state(c);
            }
            match self.rx.recv_timeout(Duration::from_secs_f64(STATE_EVERY_S)) {
                Ok(inc) => {
                    if let Some(s) = self.apply(inc, c) {
                        self.send_state(c);
                        return s;
                    }
                }
                // Ctrl-C while paused: the loop sees the stop flag after this and ends.
                Err(mpsc::RecvTimeoutError::Timeout) if self.stop.load(Ordering::Relaxed) => {
                    return Steering::Continue
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => return Steering::Stop,
            }
        }
        // While paused, a `step`'s steps send one state, after the last (below).
        let due = !self.paused
            && Instant::now().duration_since(self.last_state).as_secs_f64() >= STATE_EVERY_S;
        if self.urgent || due {
            self.send_state(c);
        }
        if self.paused {
            // The state after the last step of a `step` goes out while paused, before the wait.
            self.step_budget -= 1;
            if self.step_budget == 0 {
                self.urgent = true;
            }
        }
        if !self.paused {
            // Keep simulated time at speed × wall time since the anchor.
            let due_s = (self.t_s - self.anchor.1) / self.speed;
            let ahead_s = due_s - self.anchor.0.elapsed().as_secs_f64();
            if ahead_s > 0.0 {
                std::thread::sleep(Duration::from_secs_f64(ahead_s));
            } else if ahead_s < -MAX_LAG_S {
                self.re_anchor(self.t_s);
            }
        }
        Steering::Continue
    }

    fn spikes(&mut self, spikes: &[(u32, f64)]) {
        self.spikes.extend_from_slice(spikes);
    }

    fn live_summary(&self) -> LiveSummary {
        LiveSummary {
            speed: self.speed0,
            commands: self.log.clone(),
            final_water: self.last_settings.0.clone(),
            final_controller: self.last_settings.1,
            final_target_heading_deg: self.last_settings.2,
        }
    }
}

/// The run's progress as the pages see it: `writing` when the run folder's files are written.
struct Phases {
    hub: Arc<Hub>,
}

impl Progress for Phases {
    fn begin(&mut self, phase: &str, _: u64) {
        match phase {
            "write" => {
                self.hub.ended.store(true, Ordering::Relaxed);
                self.hub.publish(json!({"type": "writing"}));
            }
            "build" => self.hub.publish(json!({"type": "building"})),
            _ => {}
        }
    }
    fn update(&mut self, _: u64, _: Option<f64>) {}
    fn end(&mut self) {}
}

/// Sets the hub's `done` when dropped: the end of the loop's thread, however it ends.
struct Ended(Arc<Hub>);

impl Drop for Ended {
    fn drop(&mut self) {
        self.0.ended.store(true, Ordering::Relaxed);
        self.0.done.send_replace(true);
    }
}

/// A page's socket: the latest `hello`, then every event, and its commands to the loop.
async fn socket(mut ws: WebSocket, hub: Arc<Hub>) {
    // Subscribe before reading the hello: no event after it is missed.
    let mut events = hub.events.subscribe();
    let Some(first) = once_built(&hub.hello, &hub).await else {
        return;
    };
    if ws
        .send(Message::Text(first.to_string().into()))
        .await
        .is_err()
    {
        return;
    }
    hub.pages.fetch_add(1, Ordering::Relaxed);
    let (reply_tx, mut replies) = tmpsc::unbounded_channel::<String>();
    loop {
        tokio::select! {
            // Replies first: an ack is queued before the loop acts on its command, so it
            // reaches the page before any event that shows the command's effect.
            biased;
            reply = replies.recv() => {
                if let Some(text) = reply {
                    if ws.send(Message::Text(text.into())).await.is_err() {
                        return;
                    }
                }
            },
            ev = events.recv() => match ev {
                Ok(text) => {
                    if ws.send(Message::Text(text.to_string().into())).await.is_err() {
                        return;
                    }
                }
                // A page that falls behind loses state messages, not the connection.
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return,
            },
            msg = ws.recv() => {
                let text = match msg {
                    Some(Ok(Message::Text(t))) => t.to_string(),
                    Some(Ok(Message::Binary(b))) => {
                        let e = format!("commands are JSON text messages (got {} binary bytes)", b.len());
                        let _ = reply_tx.send(json!({"type": "error", "message": e}).to_string());
                        continue;
                    }
                    Some(Ok(_)) => continue,
                    Some(Err(_)) | None => return,
                };
                match parse_command(&text) {
                    Ok(cmd) => {
                        let inc = Incoming { cmd, reply: reply_tx.clone() };
                        if hub.ended.load(Ordering::Relaxed) || hub.commands.send(inc).is_err() {
                            let e = "the simulation has ended: no more commands";
                            let _ = reply_tx.send(json!({"type": "error", "message": e}).to_string());
                        }
                    }
                    Err(e) => {
                        let _ = reply_tx.send(json!({"type": "error", "message": e}).to_string());
                    }
                }
            },
        }
    }
}

/// The latest value of `w` once it is `Some`, or `None` when the run ends first (a stop during
/// the build, a build error): a request waiting for it must not hold the server open.
async fn once_built(w: &watch::Sender<Option<Arc<str>>>, hub: &Hub) -> Option<Arc<str>> {
    let mut w = w.subscribe();
    let mut done = hub.done.subscribe();
    tokio::select! {
        v = w.wait_for(Option::is_some) => v.ok().and_then(|v| v.clone()),
        _ = done.wait_for(|d| *d) => None,
    }
}

async fn page(State(hub): State<Arc<Hub>>) -> Response {
    let Some(html) = once_built(&hub.page, &hub).await else {
        let gone = (
            axum::http::StatusCode::SERVICE_UNAVAILABLE,
            "the run has ended\n",
        );
        return gone.into_response();
    };
    (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        html.to_string(),
    )
        .into_response()
}

fn router(hub: Arc<Hub>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/viewer.html", get(page))
        .route(
            "/ws",
            get(
                |State(hub): State<Arc<Hub>>, upgrade: WebSocketUpgrade| async move {
                    upgrade
                        .max_message_size(MAX_FRAME_BYTES)
                        .on_upgrade(move |ws| socket(ws, hub))
                },
            ),
        )
        .layer(axum::middleware::from_fn(crate::serve::loopback_host))
        .with_state(hub)
}

/// Run `scn` live into the run folder `dir`: serve the page on 127.0.0.1:`opts.port` (`ready`
/// gets its URL once the socket listens), run the loop paced and steered by the pages until
/// their stop, `stop` (Ctrl-C) or `duration_s`, write the folder, tell the pages, and return
/// the report.
pub fn live(
    scn: &Scenario,
    file: &str,
    dir: &Path,
    opts: &LiveOptions,
    stop: Arc<AtomicBool>,
    ready: impl FnOnce(&str),
) -> Result<RunReport> {
    if !(SPEED_RANGE[0]..=SPEED_RANGE[1]).contains(&opts.speed) {
        anyhow::bail!(
            "--speed {} is out of range (allowed: {} to {} × real time)",
            opts.speed,
            SPEED_RANGE[0],
            SPEED_RANGE[1]
        );
    }
    let (commands, rx) = mpsc::channel();
    let hub = Arc::new(Hub {
        events: broadcast::channel(1024).0,
        hello: watch::channel(None).0,
        page: watch::channel(None).0,
        commands,
        done: watch::channel(false).0,
        pages: Default::default(),
        ended: AtomicBool::new(false),
    });
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the server's runtime")?;
    let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, opts.port));
    let listener = rt
        .block_on(tokio::net::TcpListener::bind(addr))
        .with_context(|| {
            format!("listening on {addr} (is the port taken? --port 0 picks a free one)")
        })?;
    let url = format!("http://{}/", listener.local_addr()?);
    let sim = {
        let (scn, file, dir, hub) = (
            scn.clone(),
            file.to_string(),
            dir.to_path_buf(),
            hub.clone(),
        );
        let mut driver = Driver::new(&scn, hub.clone(), rx, stop.clone(), opts.speed);
        std::thread::Builder::new()
            .name("live-loop".into())
            .spawn(move || {
                // However the loop's thread ends (a panic too), the server stops.
                let _done = Ended(hub.clone());
                let mut phases = Phases { hub: hub.clone() };
                let report = app::execute_live(&scn, &file, &dir, &stop, &mut phases, &mut driver);
                let msg = match &report {
                    Ok(rep) => json!({
                        "type": "stopped",
                        "run_dir": rep.dir.display().to_string(),
                        "stop_reason": rep.summary.stop_reason.to_string(),
                        "complete": rep.summary.complete,
                    }),
                    Err(e) => json!({"type": "stopped", "run_dir": dir.display().to_string(),
                                     "stop_reason": format!("error: {e:#}"), "complete": false}),
                };
                hub.publish(msg);
                report
            })
            .context("starting the loop's thread")?
    };
    ready(&url);
    let mut done = hub.done.subscribe();
    let served = rt.block_on(async move {
        axum::serve(listener, router(hub))
            .with_graceful_shutdown(async move {
                let _ = done.wait_for(|d| *d).await;
                // Let the pages read `stopped` before the sockets close.
                tokio::time::sleep(Duration::from_millis(300)).await;
            })
            .await
    });
    let report = sim
        .join()
        .map_err(|_| anyhow::anyhow!("the live loop's thread panicked"))??;
    served.context("serving")?;
    Ok(report)
}
