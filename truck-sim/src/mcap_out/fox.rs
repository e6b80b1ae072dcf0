//! The Foxglove well-known message types `run.mcap` uses (`foxglove.SceneUpdate`,
//! `foxglove.FrameTransform`, `foxglove.LocationFix`), as plain structs serialized to JSON.
//! Field names and enum values follow Foxglove's schema reference; Foxglove recognises a
//! JSON-encoded channel by the schema's name, so the schemas written beside them (derived from
//! these structs) only describe the fields.

use schemars::JsonSchema;
use serde::Serialize;

/// A timestamp (`time`): seconds and nanoseconds.
#[derive(Debug, Clone, Copy, Default, Serialize, JsonSchema)]
pub struct Time {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds past `sec` (0 … 999 999 999).
    pub nsec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A duration (`duration`): seconds and nanoseconds.
#[derive(Debug, Clone, Copy, Default, Serialize, JsonSchema)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past `sec`.
    pub nsec: u32,
}

impl Duration {
    /// `ns` nanoseconds.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A point or vector [m].
#[derive(Debug, Clone, Copy, Default, Serialize, JsonSchema)]
pub struct Vector3 {
    /// X (east in the map frame) [m].
    pub x: f64,
    /// Y (north in the map frame) [m].
    pub y: f64,
    /// Z (up) [m].
    pub z: f64,
}

/// A rotation as a unit quaternion.
#[derive(Debug, Clone, Copy, Serialize, JsonSchema)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// A rotation by `yaw` [rad] about +Z (heading 0 = +X, counter-clockwise positive).
    pub fn yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }
}

/// A position and orientation.
#[derive(Debug, Clone, Copy, Serialize, JsonSchema)]
pub struct Pose {
    /// Position [m].
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// At `(x, y, z)` with heading `yaw` [rad].
    pub fn at(x: f64, y: f64, z: f64, yaw: f64) -> Self {
        Self {
            position: Vector3 { x, y, z },
            orientation: Quaternion::yaw(yaw),
        }
    }
}

/// An RGBA colour, each component 0 … 1.
#[derive(Debug, Clone, Copy, Serialize, JsonSchema)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha (opacity).
    pub a: f64,
}

impl Color {
    /// From components.
    pub const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Self {
        Self { r, g, b, a }
    }
}

/// A key and its value.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// A box.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct CubePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Size along each axis [m].
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// A cylinder (the obstacles: circles of the map, the tracks, the truth).
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct CylinderPrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Diameter along x and y, height along z [m].
    pub size: Vector3,
    /// Scale of the bottom face (1: a cylinder).
    pub bottom_scale: f64,
    /// Scale of the top face (1: a cylinder).
    pub top_scale: f64,
    /// Colour.
    pub color: Color,
}

/// A line strip, loop or list.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct LinePrimitive {
    /// 0: LINE_STRIP, 1: LINE_LOOP, 2: LINE_LIST.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Origin of the points.
    pub pose: Pose,
    /// Line width [m] (or pixels when `scale_invariant`).
    pub thickness: f64,
    /// Width in pixels rather than metres.
    pub scale_invariant: bool,
    /// The points.
    pub points: Vec<Vector3>,
    /// Colour of the whole line.
    pub color: Color,
    /// Per-point colours (empty: `color`).
    pub colors: Vec<Color>,
    /// Indices into `points` (empty: all in order).
    pub indices: Vec<u32>,
}

/// A text label.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct TextPrimitive {
    /// Position.
    pub pose: Pose,
    /// Always face the camera.
    pub billboard: bool,
    /// Font size (pixels when `scale_invariant`).
    pub font_size: f64,
    /// Size in pixels rather than metres.
    pub scale_invariant: bool,
    /// Colour.
    pub color: Color,
    /// The text.
    pub text: String,
}

/// One visual element of a scene; its primitives share `frame_id`.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct SceneEntity {
    /// Time of the entity.
    pub timestamp: Time,
    /// Frame of reference (`map`, `truck`, `truck_estimate`).
    pub frame_id: String,
    /// Identifier: an entity replaces an earlier one of the same id on the same topic.
    pub id: String,
    /// Removed this long after `timestamp` (0: kept until replaced or deleted).
    pub lifetime: Duration,
    /// Follows `frame_id` as that frame moves.
    pub frame_locked: bool,
    /// Key-value annotations.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows (unused).
    pub arrows: Vec<serde_json::Value>,
    /// Boxes.
    pub cubes: Vec<CubePrimitive>,
    /// Spheres (unused).
    pub spheres: Vec<serde_json::Value>,
    /// Cylinders.
    pub cylinders: Vec<CylinderPrimitive>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Triangle lists (unused).
    pub triangles: Vec<serde_json::Value>,
    /// Text labels.
    pub texts: Vec<TextPrimitive>,
    /// Models (unused).
    pub models: Vec<serde_json::Value>,
}

impl SceneEntity {
    /// An empty entity `id` in `frame_id` at `t_ns`, kept until replaced.
    pub fn new(t_ns: u64, frame_id: &str, id: impl Into<String>) -> Self {
        Self {
            timestamp: Time::from_ns(t_ns),
            frame_id: frame_id.into(),
            id: id.into(),
            lifetime: Duration::default(),
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// Removes entities published earlier on the same topic.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct SceneEntityDeletion {
    /// Entities older than this are removed.
    pub timestamp: Time,
    /// 0: MATCHING_ID (the entity `id`), 1: ALL.
    #[serde(rename = "type")]
    pub kind: u8,
    /// The entity to remove with MATCHING_ID.
    pub id: String,
}

/// `foxglove.SceneUpdate`: entities to draw in the 3D panel, deletions first.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct SceneUpdate {
    /// Entities to remove.
    pub deletions: Vec<SceneEntityDeletion>,
    /// Entities to add or replace.
    pub entities: Vec<SceneEntity>,
}

impl SceneUpdate {
    /// Replaces everything earlier on the topic with `entities`.
    pub fn replace_all(t_ns: u64, entities: Vec<SceneEntity>) -> Self {
        Self {
            deletions: vec![SceneEntityDeletion {
                timestamp: Time::from_ns(t_ns),
                kind: 1,
                id: String::new(),
            }],
            entities,
        }
    }
}

/// `foxglove.FrameTransform`: the pose of `child_frame_id` in `parent_frame_id`.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct FrameTransform {
    /// Time of the transform.
    pub timestamp: Time,
    /// Parent frame (`map`).
    pub parent_frame_id: String,
    /// Child frame (`truck`: the true rear-axle pose; `truck_estimate`: the EKF's).
    pub child_frame_id: String,
    /// Child origin in the parent frame [m].
    pub translation: Vector3,
    /// Child orientation in the parent frame.
    pub rotation: Quaternion,
}

/// `foxglove.LocationFix`: one GPS fix, WGS84.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct LocationFix {
    /// Measurement time.
    pub timestamp: Time,
    /// Frame of the receiver (`gps`).
    pub frame_id: String,
    /// Latitude [deg].
    pub latitude: f64,
    /// Longitude [deg].
    pub longitude: f64,
    /// Altitude [m] (0: the simulation is planar).
    pub altitude: f64,
    /// Position covariance [m²], row-major east, north, up.
    pub position_covariance: [f64; 9],
    /// 0: UNKNOWN, 1: APPROXIMATED, 2: DIAGONAL_KNOWN, 3: KNOWN.
    pub position_covariance_type: u8,
}
