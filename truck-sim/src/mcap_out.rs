//! `run.mcap`: every topic of a run in one MCAP file for Foxglove, PlotJuggler and any MCAP
//! reader, written with the `mcap` crate (zstd chunks, indexed) from the run directory's logs
//! (`runlog`), after the run, by the launcher: the controller's loop never sees it, and
//! `truck-sim replay` rebuilds the same file from the same logs.
//!
//! Channels (JSON encoding, `jsonschema` schemas; one message per logged message unless said):
//! - `/sensors` `truck.SensorFrame`, `/gps` `foxglove.LocationFix` (the frames with a fix),
//!   `/actuation` `truck.Actuation`, `/plan_request` `truck.PlanRequest`, `/path` `truck.Path`,
//!   `/controller_state` `truck.ControllerState`, `/truth` `truck.Truth`, `/can`
//!   `truck.CanFrame` (one per `can.log` line), `/controller_timing`, `/planner_timing`,
//!   `/plant_timing` (`wall/*.bin`);
//! - `/tf` `foxglove.FrameTransform`: `map` → `truck` from every truth message, `map` →
//!   `truck_estimate` from every controller state;
//! - `foxglove.SceneUpdate`: `/scene/static` (once: map bounds, start, goal, the footprint in
//!   `truck` and `truck_estimate`), `/scene/map` (the controller's map, at every new map
//!   version), `/scene/tracks` (every controller state), `/scene/world` (the true obstacles,
//!   every truth message), `/scene/path` (every new path, forward blue, reverse orange),
//!   `/mpc/prediction` (the MPC's predicted trajectory, a magenta line strip, from every
//!   controller state that has one: a tick the MPC solved).
//!
//! Log time is the message's sim time in lockstep runs and the recorder's wall-clock receipt
//! time (`wall/receipt_ns.bin`) in realtime runs; publish time is always the sim time. The
//! Foxglove messages' own timestamps are on the log-time base, so the 3D panel's transforms
//! line up in both.
//!
//! The channels ([`Ch`], [`channels`]) and the per-message encoding ([`Encoder`], into any
//! [`Sink`]) are shared with the live server of `truck-sim run --foxglove` (`live`), so a
//! message served live is the file's message byte for byte.

use crate::runlog::{self, LogReader, RECEIPT_TOPICS};
use config::Loaded;
use ipc_types::bus::Topic;
use ipc_types::{
    ControllerState, ControllerTiming, PathMsg, PathStatus, PlanRequest, PlannerTiming,
    PlantTiming, SensorFrame, Truth,
};
use mcap::records::{MessageHeader, Metadata};
use schemars::JsonSchema;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

mod fox;
mod views;
use fox::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, LinePrimitive, LocationFix, Pose,
    SceneEntity, SceneUpdate, TextPrimitive, Time, Vector3,
};
use views::*;

/// The file's name in a run directory.
pub const FILE: &str = "run.mcap";

/// One channel of a written file.
#[derive(Debug, Clone)]
pub struct ChannelCount {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages written.
    pub messages: u64,
}

/// What [`write`] wrote.
#[derive(Debug, Clone)]
pub struct Written {
    /// Size of the file [bytes].
    pub bytes: u64,
    /// Log time is wall-clock receipt time (a realtime run), not sim time.
    pub wall_clock: bool,
    /// Every channel, in the order added.
    pub channels: Vec<ChannelCount>,
}

/// Log and publish time of one message [ns].
#[derive(Debug, Clone, Copy)]
pub struct Stamp {
    /// Log time: sim time (lockstep) or the recorder's wall-clock receipt (realtime).
    pub log: u64,
    /// Publish time: the message's sim time.
    pub publish: u64,
}

impl Stamp {
    /// The sim time `sim_ns` (of a sample inside the message) on the log-time base.
    fn at(self, sim_ns: u64) -> u64 {
        (self.log as i128 + sim_ns as i128 - self.publish as i128).max(0) as u64
    }
    fn time(self) -> Time {
        Time::from_ns(self.log)
    }
}

/// The channels of `run.mcap` and of the live server (`truck-sim run --foxglove`), in the
/// file's order: a channel's index here is its place in [`channels`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ch {
    /// `/sensors`.
    Sensors,
    /// `/gps`.
    Gps,
    /// `/actuation`.
    Actuation,
    /// `/plan_request`.
    PlanRequest,
    /// `/path`.
    Path,
    /// `/controller_state`.
    ControllerState,
    /// `/truth`.
    Truth,
    /// `/can`.
    Can,
    /// `/controller_timing`.
    ControllerTiming,
    /// `/planner_timing`.
    PlannerTiming,
    /// `/plant_timing`.
    PlantTiming,
    /// `/tf`.
    Tf,
    /// `/scene/static`.
    SceneStatic,
    /// `/scene/map`.
    SceneMap,
    /// `/scene/tracks`.
    SceneTracks,
    /// `/scene/world`.
    SceneWorld,
    /// `/scene/path`.
    ScenePath,
    /// `/mpc/prediction`.
    MpcPrediction,
}

/// How many channels there are.
pub const CHANNEL_COUNT: usize = 18;

/// Topic, schema name and schema maker of every channel, in [`Ch`] order.
type SchemaFn = fn(&str) -> Result<Vec<u8>, String>;
const SPECS: [(Ch, &str, &str, SchemaFn); CHANNEL_COUNT] = [
    (
        Ch::Sensors,
        "/sensors",
        "truck.SensorFrame",
        schema::<SensorFrameJson>,
    ),
    (
        Ch::Gps,
        "/gps",
        "foxglove.LocationFix",
        schema::<LocationFix>,
    ),
    (
        Ch::Actuation,
        "/actuation",
        "truck.Actuation",
        schema::<ActuationJson>,
    ),
    (
        Ch::PlanRequest,
        "/plan_request",
        "truck.PlanRequest",
        schema::<PlanRequestJson>,
    ),
    (Ch::Path, "/path", "truck.Path", schema::<PathJson>),
    (
        Ch::ControllerState,
        "/controller_state",
        "truck.ControllerState",
        schema::<ControllerStateJson>,
    ),
    (Ch::Truth, "/truth", "truck.Truth", schema::<TruthJson>),
    (Ch::Can, "/can", "truck.CanFrame", schema::<CanFrameJson>),
    (
        Ch::ControllerTiming,
        "/controller_timing",
        "truck.ControllerTiming",
        schema::<ControllerTimingJson>,
    ),
    (
        Ch::PlannerTiming,
        "/planner_timing",
        "truck.PlannerTiming",
        schema::<PlannerTimingJson>,
    ),
    (
        Ch::PlantTiming,
        "/plant_timing",
        "truck.PlantTiming",
        schema::<PlantTimingJson>,
    ),
    (
        Ch::Tf,
        "/tf",
        "foxglove.FrameTransform",
        schema::<FrameTransform>,
    ),
    (
        Ch::SceneStatic,
        "/scene/static",
        "foxglove.SceneUpdate",
        schema::<SceneUpdate>,
    ),
    (
        Ch::SceneMap,
        "/scene/map",
        "foxglove.SceneUpdate",
        schema::<SceneUpdate>,
    ),
    (
        Ch::SceneTracks,
        "/scene/tracks",
        "foxglove.SceneUpdate",
        schema::<SceneUpdate>,
    ),
    (
        Ch::SceneWorld,
        "/scene/world",
        "foxglove.SceneUpdate",
        schema::<SceneUpdate>,
    ),
    (
        Ch::ScenePath,
        "/scene/path",
        "foxglove.SceneUpdate",
        schema::<SceneUpdate>,
    ),
    (
        Ch::MpcPrediction,
        "/mpc/prediction",
        "foxglove.SceneUpdate",
        schema::<SceneUpdate>,
    ),
];

// The table is in `Ch` order, so `ch as usize` indexes it.
const _: () = {
    let mut i = 0;
    while i < CHANNEL_COUNT {
        assert!(SPECS[i].0 as usize == i);
        i += 1;
    }
};

/// One channel: its topic and its JSON schema (message encoding `json`, schema encoding
/// `jsonschema`).
#[derive(Debug, Clone)]
pub struct Channel {
    /// Topic.
    pub topic: &'static str,
    /// Schema name (`truck.*`, or Foxglove's `foxglove.*`).
    pub schema_name: &'static str,
    /// The JSON schema, as bytes of JSON text.
    pub schema: Vec<u8>,
}

/// Every channel, in [`Ch`] order.
pub fn channels() -> Result<Vec<Channel>, String> {
    SPECS
        .iter()
        .map(|&(_, topic, schema_name, make)| {
            Ok(Channel {
                topic,
                schema_name,
                schema: make(schema_name)?,
            })
        })
        .collect()
}

/// Drops the `null` alternative of nullable types and inlines nothing else: Foxglove's
/// schema reader wants one type per field; a `null` value still parses.
fn single_types(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            if let Some(serde_json::Value::Array(types)) = m.get("type") {
                let rest: Vec<_> = types.iter().filter(|t| *t != "null").cloned().collect();
                if rest.len() == 1 {
                    m.insert("type".into(), rest[0].clone());
                }
            }
            for x in m.values_mut() {
                single_types(x);
            }
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(single_types),
        _ => {}
    }
}

/// The JSON schema of `S`, titled `name`.
fn schema<S: JsonSchema>(name: &str) -> Result<Vec<u8>, String> {
    let gen = schemars::generate::SchemaSettings::draft07()
        .with(|s| s.inline_subschemas = true)
        .into_generator();
    let mut schema =
        serde_json::to_value(gen.into_root_schema_for::<S>()).map_err(|e| e.to_string())?;
    single_types(&mut schema);
    if let Some(m) = schema.as_object_mut() {
        m.insert("title".into(), name.into());
    }
    serde_json::to_vec(&schema).map_err(|e| e.to_string())
}
/// The sim time a message refers to.
trait SimTime {
    fn sim_ns(&self) -> u64;
}

macro_rules! sim_time {
    ($($t:ty),*) => {$(impl SimTime for $t {
        fn sim_ns(&self) -> u64 {
            self.header.sim_time_ns
        }
    })*};
}
sim_time!(
    SensorFrame,
    ipc_types::Actuation,
    PlanRequest,
    PathMsg,
    ControllerState,
    Truth,
    ControllerTiming,
    PlannerTiming,
    PlantTiming
);

/// One time-ordered stream of messages to write.
trait Feed {
    /// Log time of the next message; `None` when done.
    fn next_log(&self) -> Option<u64>;
    /// Writes the next message (and what derives from it) and moves on.
    fn emit(&mut self, out: &mut Out) -> Result<(), String>;
}

/// A topic's log, with its receipt times in realtime runs.
struct LogFeed<T, F> {
    reader: Option<LogReader<T>>,
    next: Option<(Box<T>, Stamp)>,
    receipts: Option<std::vec::IntoIter<u64>>,
    on: F,
}

impl<T, F> LogFeed<T, F>
where
    T: DeserializeOwned + SimTime,
    F: FnMut(&T, Stamp, &mut Out) -> Result<(), String>,
{
    fn new(dir: &Path, topic: Topic, receipts: Option<Vec<u64>>, on: F) -> Result<Self, String> {
        let mut f = Self {
            reader: LogReader::open(&runlog::log_path(dir, topic))?,
            next: None,
            receipts: receipts.map(|r| r.into_iter()),
            on,
        };
        f.advance(topic.name())?;
        Ok(f)
    }

    fn advance(&mut self, what: &str) -> Result<(), String> {
        self.next = None;
        let Some(r) = &mut self.reader else {
            return Ok(());
        };
        if let Some(m) = r.next_msg()? {
            let publish = m.sim_ns();
            let log = match &mut self.receipts {
                Some(it) => it
                    .next()
                    .ok_or_else(|| format!("{what}: more messages than receipt times"))?,
                None => publish,
            };
            self.next = Some((Box::new(m), Stamp { log, publish }));
        }
        Ok(())
    }
}

impl<T, F> Feed for LogFeed<T, F>
where
    T: DeserializeOwned + SimTime,
    F: FnMut(&T, Stamp, &mut Out) -> Result<(), String>,
{
    fn next_log(&self) -> Option<u64> {
        self.next.as_ref().map(|(_, s)| s.log)
    }
    fn emit(&mut self, out: &mut Out) -> Result<(), String> {
        if let Some((m, st)) = self.next.take() {
            (self.on)(&m, st, out)?;
            self.advance("log")?;
        }
        Ok(())
    }
}

/// The CAN frames of `can.log`.
struct CanFeed {
    frames: Vec<(Stamp, ipc_types::can::CanFrame)>,
    i: usize,
}

impl Feed for CanFeed {
    fn next_log(&self) -> Option<u64> {
        self.frames.get(self.i).map(|(s, _)| s.log)
    }
    fn emit(&mut self, out: &mut Out) -> Result<(), String> {
        if let Some((st, f)) = self.frames.get(self.i) {
            out.enc.can_frame(f, *st, &mut out.file)?;
            self.i += 1;
        }
        Ok(())
    }
}

const GREY: Color = Color::rgba(0.45, 0.45, 0.45, 0.9);
const RED: Color = Color::rgba(0.84, 0.15, 0.16, 0.9);
const BLUE: Color = Color::rgba(0.12, 0.47, 0.71, 1.0);
const ORANGE: Color = Color::rgba(1.0, 0.5, 0.05, 1.0);
const GREEN: Color = Color::rgba(0.17, 0.63, 0.17, 1.0);
const MAP_BROWN: Color = Color::rgba(0.55, 0.34, 0.29, 0.6);
const TRACK_PURPLE: Color = Color::rgba(0.58, 0.4, 0.74, 0.7);
const WHITE: Color = Color::rgba(1.0, 1.0, 1.0, 1.0);
const PREDICTION_MAGENTA: Color = Color::rgba(0.89, 0.1, 0.6, 1.0);

/// Ticks a drawn MPC prediction outlives its own: a later tick's replaces it, and it is gone
/// this many periods after the last tick the MPC solved (holding, a failed solve, the goal).
const PREDICTION_LIFETIME_TICKS: f64 = 3.0;

/// A circle of the plane as a cylinder of `height` standing on the ground.
fn disc(x: f64, y: f64, r: f64, height: f64, color: Color) -> CylinderPrimitive {
    CylinderPrimitive {
        pose: Pose::at(x, y, 0.5 * height, 0.0),
        size: Vector3 {
            x: 2.0 * r,
            y: 2.0 * r,
            z: height,
        },
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    }
}

fn label(x: f64, y: f64, z: f64, text: String) -> TextPrimitive {
    TextPrimitive {
        pose: Pose::at(x, y, z, 0.0),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: WHITE,
        text,
    }
}

fn line(kind: u8, points: Vec<Vector3>, color: Color, colors: Vec<Color>) -> LinePrimitive {
    LinePrimitive {
        kind,
        pose: Pose::at(0.0, 0.0, 0.0, 0.0),
        thickness: 0.3,
        scale_invariant: false,
        points,
        color,
        colors,
        indices: Vec::new(),
    }
}

fn transform(st: Stamp, child: &str, x: f64, y: f64, heading: f64) -> FrameTransform {
    FrameTransform {
        timestamp: st.time(),
        parent_frame_id: "map".into(),
        child_frame_id: child.into(),
        translation: Vector3 { x, y, z: 0.0 },
        rotation: fox::Quaternion::yaw(heading),
    }
}

/// `/scene/static`: map bounds, start, goal, and the footprint in the truck's two frames.
fn static_scene(loaded: &Loaded, t_ns: u64) -> SceneUpdate {
    let s = &loaded.scenario;
    let m = &s.map;
    let v3 = |x, y| Vector3 { x, y, z: 0.0 };
    let mut bounds = SceneEntity::new(t_ns, "map", "map_bounds");
    bounds.lines.push(line(
        1,
        vec![
            v3(m.x_min, m.y_min),
            v3(m.x_max, m.y_min),
            v3(m.x_max, m.y_max),
            v3(m.x_min, m.y_max),
        ],
        WHITE,
        Vec::new(),
    ));
    let mut goal = SceneEntity::new(t_ns, "map", "goal");
    goal.cylinders
        .push(disc(s.goal.x, s.goal.y, 0.5, 0.2, GREEN));
    goal.texts
        .push(label(s.goal.x, s.goal.y, 1.0, "goal".into()));
    let mut start = SceneEntity::new(t_ns, "map", "start");
    start
        .cylinders
        .push(disc(s.start.x, s.start.y, 0.5, 0.2, WHITE));
    let fp = loaded.params.vehicle.footprint();
    let body = |frame: &str, color: Color| {
        let mut e = SceneEntity::new(t_ns, frame, format!("{frame}_footprint"));
        e.frame_locked = true;
        e.cubes.push(CubePrimitive {
            pose: Pose::at(0.5 * (fp.front_m - fp.rear_m), 0.0, 1.5, 0.0),
            size: Vector3 {
                x: fp.front_m + fp.rear_m,
                y: 2.0 * fp.half_width_m,
                z: 3.0,
            },
            color,
        });
        e
    };
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![
            bounds,
            goal,
            start,
            body("truck", Color::rgba(0.12, 0.47, 0.71, 0.8)),
            body("truck_estimate", Color::rgba(1.0, 1.0, 1.0, 0.25)),
        ],
    }
}

fn path_scene(p: &PathMsg, st: Stamp) -> SceneUpdate {
    let pts = p.points();
    let mut e = SceneEntity::new(st.log, "map", "path");
    e.metadata.push(fox::KeyValuePair {
        key: "request_id".into(),
        value: p.request_id.to_string(),
    });
    e.lines.push(line(
        0,
        pts.iter()
            .map(|q| Vector3 {
                x: q.x,
                y: q.y,
                z: 0.05,
            })
            .collect(),
        BLUE,
        pts.iter()
            .map(|q| if q.speed < 0.0 { ORANGE } else { BLUE })
            .collect(),
    ));
    SceneUpdate::replace_all(st.log, vec![e])
}

/// `/mpc/prediction`: the MPC's predicted trajectory of the tick, one line strip in `map` that
/// replaces the last (same entity id) and expires after `lifetime_ns`.
fn prediction_scene(s: &ControllerState, st: Stamp, lifetime_ns: u64) -> SceneUpdate {
    let p = &s.prediction;
    let mut e = SceneEntity::new(st.log, "map", "mpc_prediction");
    e.lifetime = fox::Duration::from_ns(lifetime_ns);
    e.metadata.push(fox::KeyValuePair {
        key: "tick".into(),
        value: s.tick.to_string(),
    });
    e.metadata.push(fox::KeyValuePair {
        key: "step_s".into(),
        value: p.step_s.to_string(),
    });
    let mut l = line(
        0,
        p.points()
            .iter()
            .map(|q| Vector3 {
                x: q.x,
                y: q.y,
                z: 0.1,
            })
            .collect(),
        PREDICTION_MAGENTA,
        Vec::new(),
    );
    l.thickness = 0.2;
    e.lines.push(l);
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![e],
    }
}

fn map_scene(s: &ControllerState, st: Stamp) -> SceneUpdate {
    let entities = s
        .map
        .obstacles()
        .iter()
        .map(|o| {
            let mut e = SceneEntity::new(st.log, "map", format!("map_{}", o.id));
            e.cylinders.push(disc(o.x, o.y, o.radius, 1.0, MAP_BROWN));
            e.texts.push(label(o.x, o.y, 1.5, format!("map {}", o.id)));
            e
        })
        .collect();
    SceneUpdate::replace_all(st.log, entities)
}

fn tracks_scene(s: &ControllerState, st: Stamp) -> SceneUpdate {
    let entities = s
        .tracks
        .tracks()
        .iter()
        .map(|t| {
            let mut e = SceneEntity::new(st.log, "map", format!("track_{}", t.id));
            e.cylinders
                .push(disc(t.x, t.y, t.radius, 1.2, TRACK_PURPLE));
            // One second of the track's predicted motion.
            let (sn, cs) = t.heading.sin_cos();
            e.lines.push(line(
                2,
                vec![
                    Vector3 {
                        x: t.x,
                        y: t.y,
                        z: 1.2,
                    },
                    Vector3 {
                        x: t.x + t.speed * cs,
                        y: t.y + t.speed * sn,
                        z: 1.2,
                    },
                ],
                TRACK_PURPLE,
                Vec::new(),
            ));
            e
        })
        .collect();
    SceneUpdate::replace_all(st.log, entities)
}

fn world_scene(t: &Truth, st: Stamp) -> SceneUpdate {
    let entities = t
        .obstacles()
        .iter()
        .filter(|o| o.active)
        .map(|o| {
            let mut e = SceneEntity::new(st.log, "map", format!("obstacle_{}", o.id));
            let c = if o.moving { RED } else { GREY };
            e.cylinders.push(disc(o.x, o.y, o.radius, 2.0, c));
            e
        })
        .collect();
    SceneUpdate::replace_all(st.log, entities)
}

/// Where encoded messages go: `run.mcap`, or the live server's clients (`live`).
pub trait Sink {
    /// Whether a message of `ch` is wanted now: the file wants every one, the live server those
    /// of the channels a client subscribed to; the encoder skips the JSON of the others.
    fn wants(&self, ch: Ch) -> bool;
    /// Takes one message of `ch`: its JSON, as it goes into the file.
    fn put(&mut self, ch: Ch, st: Stamp, json: &[u8]) -> Result<(), String>;
}

/// Turns the logged messages into the channels' messages: each logged message into its own
/// channel's JSON and the Foxglove messages derived from it. `run.mcap` and the live server
/// both go through it, so a live message is the file's message byte for byte.
pub struct Encoder {
    buf: Vec<u8>,
    /// GPS position variance of the scenario [m²] (`/gps` covariance).
    gps_var: f64,
    /// The map version of the last `/scene/map`.
    last_map: Option<u32>,
    /// Lifetime of a drawn MPC prediction [ns].
    prediction_lifetime_ns: u64,
}

impl Encoder {
    /// An encoder for a run of `loaded`.
    pub fn new(loaded: &Loaded) -> Self {
        Self {
            buf: Vec::with_capacity(1 << 16),
            gps_var: loaded.params.sensors.gps.position_std_m.powi(2),
            last_map: None,
            prediction_lifetime_ns: (PREDICTION_LIFETIME_TICKS * 1e9
                / loaded.params.controller.rate_hz)
                .round() as u64,
        }
    }

    /// Gives `sink` the JSON of `msg()` on `ch`, if it wants it.
    fn put<S: Sink + ?Sized, T: Serialize>(
        &mut self,
        sink: &mut S,
        ch: Ch,
        st: Stamp,
        msg: impl FnOnce() -> T,
    ) -> Result<(), String> {
        if !sink.wants(ch) {
            return Ok(());
        }
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &msg()).map_err(|e| e.to_string())?;
        sink.put(ch, st, &self.buf)
    }

    /// `/scene/static` at `st`: map bounds, start, goal, the footprint.
    pub fn static_scene<S: Sink + ?Sized>(
        &mut self,
        loaded: &Loaded,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::SceneStatic, st, || static_scene(loaded, st.log))
    }

    /// `/sensors`, and `/gps` when the frame has a fix.
    pub fn sensors<S: Sink + ?Sized>(
        &mut self,
        f: &SensorFrame,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::Sensors, st, || SensorFrameJson::from(f))?;
        if f.gps.valid {
            let var = self.gps_var;
            self.put(sink, Ch::Gps, st, || LocationFix {
                timestamp: Time::from_ns(st.at(f.gps.t_ns)),
                frame_id: "gps".into(),
                latitude: f.gps.lat_deg,
                longitude: f.gps.lon_deg,
                altitude: 0.0,
                position_covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 0.0],
                position_covariance_type: 2,
            })?;
        }
        Ok(())
    }

    /// `/actuation`.
    pub fn actuation<S: Sink + ?Sized>(
        &mut self,
        a: &ipc_types::Actuation,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::Actuation, st, || ActuationJson::from(a))
    }

    /// `/can`: one frame; the publish time is the candump stamp (the command's sim time, to
    /// the microsecond).
    pub fn can_frame<S: Sink + ?Sized>(
        &mut self,
        f: &ipc_types::can::CanFrame,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::Can, st, || CanFrameJson::new(st.publish, f))
    }

    /// `/plan_request`.
    pub fn plan_request<S: Sink + ?Sized>(
        &mut self,
        r: &PlanRequest,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::PlanRequest, st, || PlanRequestJson::from(r))
    }

    /// `/path`, and `/scene/path` for a new path.
    pub fn path<S: Sink + ?Sized>(
        &mut self,
        p: &PathMsg,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::Path, st, || PathJson::from(p))?;
        if p.status == PathStatus::NewPath {
            self.put(sink, Ch::ScenePath, st, || path_scene(p, st))?;
        }
        Ok(())
    }

    /// `/controller_state`, `/tf` (`truck_estimate`), `/scene/map` at a new map version,
    /// `/scene/tracks`, and `/mpc/prediction` when the state has one.
    pub fn controller_state<S: Sink + ?Sized>(
        &mut self,
        s: &ControllerState,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::ControllerState, st, || {
            ControllerStateJson::from(s)
        })?;
        let p = &s.estimate.pose;
        self.put(sink, Ch::Tf, st, || {
            transform(st, "truck_estimate", p.x, p.y, p.heading)
        })?;
        if self.last_map != Some(s.map.version) {
            self.last_map = Some(s.map.version);
            self.put(sink, Ch::SceneMap, st, || map_scene(s, st))?;
        }
        self.put(sink, Ch::SceneTracks, st, || tracks_scene(s, st))?;
        if s.prediction.count > 0 {
            let life = self.prediction_lifetime_ns;
            self.put(sink, Ch::MpcPrediction, st, || {
                prediction_scene(s, st, life)
            })?;
        }
        Ok(())
    }

    /// `/truth`, `/tf` (`truck`) and `/scene/world`.
    pub fn truth<S: Sink + ?Sized>(
        &mut self,
        t: &Truth,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::Truth, st, || TruthJson::from(t))?;
        let k = &t.truck;
        self.put(sink, Ch::Tf, st, || transform(st, "truck", k.x, k.y, k.psi))?;
        self.put(sink, Ch::SceneWorld, st, || world_scene(t, st))
    }

    /// `/controller_timing`.
    pub fn controller_timing<S: Sink + ?Sized>(
        &mut self,
        t: &ControllerTiming,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::ControllerTiming, st, || {
            ControllerTimingJson::from(t)
        })
    }

    /// `/planner_timing`.
    pub fn planner_timing<S: Sink + ?Sized>(
        &mut self,
        t: &PlannerTiming,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::PlannerTiming, st, || PlannerTimingJson::from(t))
    }

    /// `/plant_timing`.
    pub fn plant_timing<S: Sink + ?Sized>(
        &mut self,
        t: &PlantTiming,
        st: Stamp,
        sink: &mut S,
    ) -> Result<(), String> {
        self.put(sink, Ch::PlantTiming, st, || PlantTimingJson::from(t))
    }
}

/// `run.mcap` as a [`Sink`].
struct McapFile {
    w: mcap::Writer<BufWriter<File>>,
    /// The file's channel id of every [`Ch`].
    ids: Vec<u16>,
    seq: Vec<u32>,
    channels: Vec<ChannelCount>,
}

impl McapFile {
    /// Adds every channel (a schema record per channel; the writer keeps one of equal ones).
    fn add_channels(&mut self, chans: &[Channel]) -> Result<(), String> {
        for c in chans {
            let sid = self
                .w
                .add_schema(c.schema_name, "jsonschema", &c.schema)
                .map_err(|e| e.to_string())?;
            let cid = self
                .w
                .add_channel(sid, c.topic, "json", &BTreeMap::new())
                .map_err(|e| e.to_string())?;
            self.ids.push(cid);
            self.seq.push(0);
            self.channels.push(ChannelCount {
                topic: c.topic.into(),
                schema: c.schema_name.into(),
                messages: 0,
            });
        }
        Ok(())
    }
}

impl Sink for McapFile {
    fn wants(&self, _: Ch) -> bool {
        true
    }
    fn put(&mut self, ch: Ch, st: Stamp, json: &[u8]) -> Result<(), String> {
        let i = ch as usize;
        let header = MessageHeader {
            channel_id: self.ids[i],
            sequence: self.seq[i],
            log_time: st.log,
            publish_time: st.publish,
        };
        self.w
            .write_to_known_channel(&header, json)
            .map_err(|e| format!("writing {FILE}: {e}"))?;
        self.seq[i] = self.seq[i].wrapping_add(1);
        self.channels[i].messages += 1;
        Ok(())
    }
}

/// The encoder and the file, as the feeds write into them.
struct Out {
    enc: Encoder,
    file: McapFile,
}

/// Writes `dir/run.mcap` from the run directory's logs (`log/`, `wall/`, `can.log`);
/// `loaded` is the run's scenario (map bounds, goal, footprint, GPS σ).
///
/// The file is written beside as `run.mcap.partial` and renamed when complete: a replay that
/// fails (logs of an older message layout) leaves the directory's run.mcap as it was.
pub fn write(dir: &Path, loaded: &Loaded) -> Result<Written, String> {
    let path = dir.join(FILE);
    let partial = dir.join(format!("{FILE}.partial"));
    match write_to(dir, loaded, &partial) {
        Ok(w) => {
            std::fs::rename(&partial, &path)
                .map_err(|e| format!("cannot rename to {}: {e}", path.display()))?;
            Ok(w)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&partial);
            Err(e)
        }
    }
}

/// [`write`] into `path`.
fn write_to(dir: &Path, loaded: &Loaded, path: &Path) -> Result<Written, String> {
    let receipts = runlog::receipt_times(dir)?;
    let wall_clock = receipts.is_some();
    let mut receipts: Vec<Option<Vec<u64>>> = match receipts {
        Some(r) => r.into_iter().map(Some).collect(),
        None => vec![None; RECEIPT_TOPICS.len()],
    };
    let mut take = |t: Topic| receipts[runlog::receipt_index(t) as usize].take();

    // CAN frames: candump stamps are the commands' sim times; in realtime the frames went out
    // when the recorder took the command, so their log time is that command's receipt time.
    let can_frames = match plant_sim::can_io::parse_candump_file(&dir.join("can.log")) {
        Ok(f) => f,
        Err(plant_sim::can_io::CanLogError::Io(e)) if e.kind() == std::io::ErrorKind::NotFound => {
            Vec::new()
        }
        Err(e) => return Err(e.to_string()),
    };
    let act_receipts = take(Topic::Actuation);
    let act_wall: Vec<(u64, u64)> = match &act_receipts {
        Some(r) => runlog::read_all::<ipc_types::Actuation>(dir, Topic::Actuation)?
            .iter()
            .map(|a| a.header.sim_time_ns)
            .zip(r.iter().copied())
            .collect(),
        None => Vec::new(),
    };
    let can_stamped: Vec<(Stamp, ipc_types::can::CanFrame)> = can_frames
        .into_iter()
        .map(|f| {
            let log = if act_receipts.is_some() {
                let i = act_wall.partition_point(|&(s, _)| s < f.t_ns);
                act_wall.get(i).map(|&(_, w)| w).unwrap_or(f.t_ns)
            } else {
                f.t_ns
            };
            (
                Stamp {
                    log,
                    publish: f.t_ns,
                },
                f.frame,
            )
        })
        .collect();

    let file = File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    let w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .create(BufWriter::with_capacity(1 << 16, file))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Out {
        enc: Encoder::new(loaded),
        file: McapFile {
            w,
            ids: Vec::new(),
            seq: Vec::new(),
            channels: Vec::new(),
        },
    };

    let mut meta = BTreeMap::new();
    let s = &loaded.scenario;
    meta.insert("scenario".to_string(), s.name.clone());
    meta.insert("seed".to_string(), s.seed.to_string());
    meta.insert(
        "controller".to_string(),
        loaded.params.controller.kind.as_str().to_string(),
    );
    meta.insert(
        "log_time".to_string(),
        if wall_clock {
            "wall clock (CLOCK_REALTIME) at the recorder's receipt; publish time is sim time"
        } else {
            "sim time since the start of the run (lockstep); publish time the same"
        }
        .to_string(),
    );
    meta.insert(
        "frames".to_string(),
        "map: local ENU frame of the scenario (x east, y north) [m]; truck, truck_estimate: rear axle, x forward".to_string(),
    );
    out.file
        .w
        .write_metadata(&Metadata {
            name: "run".into(),
            metadata: meta,
        })
        .map_err(|e| e.to_string())?;

    out.file.add_channels(&channels()?)?;

    let mut feeds: Vec<Box<dyn Feed>> = vec![
        Box::new(LogFeed::new(
            dir,
            Topic::Sensors,
            take(Topic::Sensors),
            |f: &SensorFrame, st, out: &mut Out| out.enc.sensors(f, st, &mut out.file),
        )?),
        Box::new(LogFeed::new(
            dir,
            Topic::Actuation,
            act_receipts,
            |a: &ipc_types::Actuation, st, out: &mut Out| out.enc.actuation(a, st, &mut out.file),
        )?),
        Box::new(LogFeed::new(
            dir,
            Topic::PlanRequest,
            take(Topic::PlanRequest),
            |r: &PlanRequest, st, out: &mut Out| out.enc.plan_request(r, st, &mut out.file),
        )?),
        Box::new(LogFeed::new(
            dir,
            Topic::Path,
            take(Topic::Path),
            |p: &PathMsg, st, out: &mut Out| out.enc.path(p, st, &mut out.file),
        )?),
        Box::new(LogFeed::new(
            dir,
            Topic::ControllerState,
            take(Topic::ControllerState),
            |s: &ControllerState, st, out: &mut Out| out.enc.controller_state(s, st, &mut out.file),
        )?),
        Box::new(LogFeed::new(
            dir,
            Topic::Truth,
            take(Topic::Truth),
            |t: &Truth, st, out: &mut Out| out.enc.truth(t, st, &mut out.file),
        )?),
        Box::new(LogFeed::new(
            dir,
            Topic::ControllerTiming,
            take(Topic::ControllerTiming),
            |t: &ControllerTiming, st, out: &mut Out| {
                out.enc.controller_timing(t, st, &mut out.file)
            },
        )?),
        Box::new(LogFeed::new(
            dir,
            Topic::PlannerTiming,
            take(Topic::PlannerTiming),
            |t: &PlannerTiming, st, out: &mut Out| out.enc.planner_timing(t, st, &mut out.file),
        )?),
        Box::new(LogFeed::new(
            dir,
            Topic::PlantTiming,
            take(Topic::PlantTiming),
            |t: &PlantTiming, st, out: &mut Out| out.enc.plant_timing(t, st, &mut out.file),
        )?),
        Box::new(CanFeed {
            frames: can_stamped,
            i: 0,
        }),
    ];

    // The static scene at the first message's time, then every feed merged in log-time order
    // (ties in the order above: sensors before the command that answers them).
    let first = feeds.iter().filter_map(|f| f.next_log()).min().unwrap_or(0);
    out.enc.static_scene(
        loaded,
        Stamp {
            log: first,
            publish: first,
        },
        &mut out.file,
    )?;
    while let Some(i) = (0..feeds.len())
        .filter_map(|i| feeds[i].next_log().map(|t| (t, i)))
        .min()
        .map(|(_, i)| i)
    {
        feeds[i].emit(&mut out)?;
    }
    drop(feeds);
    out.file
        .w
        .finish()
        .map_err(|e| format!("finishing {}: {e}", path.display()))?;
    let channels = std::mem::take(&mut out.file.channels);
    drop(out);
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(Written {
        bytes,
        wall_clock,
        channels,
    })
}
