//! The 3D scene of a cable robot as Foxglove's well-known messages: one
//! `foxglove.SceneUpdate` with everything, and the `foxglove.FrameTransform` world →
//! platform.
//!
//! Everything is drawn from the robot file ([`Robot`]) and the newest samples
//! ([`Latest`]); nothing assumes a number of cables or of degrees of freedom:
//!
//! | entity id          | what                                                        |
//! |--------------------|-------------------------------------------------------------|
//! | `frame`            | the frame box as 12 edges, each anchor B_i as a sphere        |
//! | `cable/<i>`        | cable i from its anchor to its attachment R a_i + P at the measured pose, with a label `name 12.3 N` |
//! | `platform`         | a box over the attachment points, at the measured position, turned by its quaternion |
//! | `reference`        | a sphere at the reference x_d                                 |
//! | `trail/measured`   | the measured path of the last [`ViewSettings::trail_s`] seconds |
//! | `trail/reference`  | the reference's path over the same time                       |
//!
//! The workspace goes on a channel of its own, `workspace`, as a `foxglove.PointCloud`
//! computed once ([`WorkspaceCloud`]).
//!
//! **Colours.** A cable is coloured by its *measured* tension T on a straight scale from
//! blue at f_min to red at f_max: with u = (T − f_min) / (f_max − f_min) clamped to
//! [0, 1], the colour is (r, g, b) = (u, 0, 1 − u) ([`tension_colour`]). A cable **near
//! slack** (T ≤ f_min + [`SLACK_SHARE`] · (f_max − f_min), or below f_min) is drawn
//! apart, since it no longer holds the platform: grey, thin and dashed, its label saying
//! `slack`. Before any tension is measured a cable is white and thin, labelled `– N`.
//!
//! **Every update is whole.** The frame, the anchors and the trails go out with each
//! update (a few kB): a client that joins late, or a log opened in the middle, draws the
//! whole robot from any single message, with no history to replay. Every entity is in
//! the `world` frame (so no transform is needed to draw it); the platform's frame comes
//! as the transform too, for panels that follow it.
//!
//! Each entity carries what it was drawn from in its metadata (the pose's and the
//! feedback's tick, the tensions), so a test or a person can check a drawing against
//! the log.

use foxglove::schemas::{
    line_primitive, Color, CubePrimitive, FrameTransform, KeyValuePair, LinePrimitive, Point3,
    Pose as FoxPose, Quaternion as FoxQuaternion, SceneEntity, SceneUpdate, SpherePrimitive,
    TextPrimitive, Timestamp, Vector3 as FoxVector3,
};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use taut_core::msg::{DriveFeedback, Pose, Reference, TensionSetpoint, MAX_CABLES};
use taut_domain::kinematics::{attachment_point, PlatformPose};
use taut_domain::robot::Robot;

pub use crate::trail::{Trail, TRAIL_POINTS};
pub use cloud::{margin_colour, WorkspaceCloud, POINT_STRIDE, WORKSPACE_GRID_MM};

mod cloud;

/// The fixed frame every entity is drawn in.
pub const WORLD_FRAME: &str = "world";
/// The platform's frame (child of [`WORLD_FRAME`] in the transform).
pub const PLATFORM_FRAME: &str = "platform";

/// A cable reads as near slack at or below f_min plus this share of f_max − f_min: 2 %
/// (3.98 N on the lab robot's 1 .. 150 N). Below it a cable is close to losing its hold.
pub const SLACK_SHARE: f64 = 0.02;

/// Dashes a near-slack cable is drawn with.
pub const SLACK_DASHES: usize = 12;

/// What the scene shows besides the robot file and the samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewSettings {
    /// Length of the measured and reference trails, s. Default 5.
    pub trail_s: f64,
}

impl Default for ViewSettings {
    fn default() -> Self {
        Self { trail_s: 5.0 }
    }
}

/// The newest sample of each topic the scene is drawn from (`None`: none yet).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Latest {
    /// `pose`: the measured platform pose.
    pub pose: Option<Pose>,
    /// `reference`: the desired position.
    pub reference: Option<Reference>,
    /// `drive/feedback`: the measured tensions.
    pub feedback: Option<DriveFeedback>,
    /// `tension`: the setpoints.
    pub setpoint: Option<TensionSetpoint>,
}

/// The colour of a cable under tension `t_n` on the blue (f_min) → red (f_max) scale
/// (see the module docs).
pub fn tension_colour(t_n: f64, f_min_n: f64, f_max_n: f64) -> Color {
    let span = f_max_n - f_min_n;
    let u = if span > 0.0 && t_n.is_finite() {
        ((t_n - f_min_n) / span).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Color {
        r: u,
        g: 0.0,
        b: 1.0 - u,
        a: 1.0,
    }
}

/// True when tension `t_n` is near slack: at or below f_min + [`SLACK_SHARE`] of the
/// range (a tension that is not a number counts as slack: nothing says it holds).
pub fn near_slack(t_n: f64, f_min_n: f64, f_max_n: f64) -> bool {
    !t_n.is_finite() || t_n <= f_min_n + SLACK_SHARE * (f_max_n - f_min_n)
}

/// Grey: a near-slack cable.
pub const SLACK_COLOUR: Color = Color {
    r: 0.55,
    g: 0.55,
    b: 0.55,
    a: 1.0,
};
/// White: a cable whose tension was not measured yet.
pub const UNKNOWN_COLOUR: Color = Color {
    r: 1.0,
    g: 1.0,
    b: 1.0,
    a: 0.8,
};

/// The platform pose of a `pose` sample: its position, and its quaternion normalised
/// (the identity when it has no length or is not finite, e.g. a default sample).
pub fn platform_pose(p: &Pose) -> PlatformPose {
    let [x, y, z, w] = p.orientation_xyzw;
    let q = Quaternion::new(w, x, y, z);
    let rotation = if q.coords.iter().all(|c| c.is_finite()) && q.norm() > 1e-9 {
        UnitQuaternion::from_quaternion(q)
    } else {
        UnitQuaternion::identity()
    };
    PlatformPose {
        position: Vector3::from(p.position_m),
        rotation,
    }
}

/// Each cable's end points at `pose`: (anchor B_i, attachment R a_i + P), in drive order.
pub fn cable_ends(robot: &Robot, pose: &PlatformPose) -> Vec<([f64; 3], [f64; 3])> {
    (0..robot.n_cables())
        .map(|i| {
            let b = robot.anchors_m[i];
            let a = attachment_point(robot, pose, i);
            ([b.x, b.y, b.z], [a.x, a.y, a.z])
        })
        .collect()
}

/// Number of tensions a sample's arrays are cut to: the robot's drives.
pub fn cable_count(robot: &Robot) -> usize {
    robot.n_drives().min(MAX_CABLES)
}

/// A foxglove timestamp from ns (since the epoch for a wall-clock stamp).
pub fn timestamp(t_ns: u64) -> Timestamp {
    Timestamp::new(
        (t_ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
        (t_ns % 1_000_000_000) as u32,
    )
}

fn point(p: [f64; 3]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn vector(p: [f64; 3]) -> FoxVector3 {
    FoxVector3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn quaternion(q: &UnitQuaternion<f64>) -> FoxQuaternion {
    FoxQuaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn at(p: [f64; 3]) -> FoxPose {
    FoxPose {
        position: Some(vector(p)),
        orientation: Some(quaternion(&UnitQuaternion::identity())),
    }
}

fn kv(key: &str, value: impl ToString) -> KeyValuePair {
    KeyValuePair {
        key: key.to_string(),
        value: value.to_string(),
    }
}

fn line(kind: line_primitive::Type, points: Vec<Point3>, px: f64, colour: Color) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: Some(at([0.0; 3])),
        thickness: px,
        scale_invariant: true,
        points,
        color: Some(colour),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// `a + s (b − a)`.
fn lerp(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [0, 1, 2].map(|k| a[k] + s * (b[k] - a[k]))
}

/// A dashed line from `a` to `b` as a LINE_LIST: [`SLACK_DASHES`] dashes with gaps of
/// the same length between them, the first starting at `a`, the last ending at `b`.
fn dashes(a: [f64; 3], b: [f64; 3]) -> Vec<Point3> {
    let pieces = (2 * SLACK_DASHES - 1) as f64;
    (0..SLACK_DASHES)
        .flat_map(|j| {
            let s0 = (2 * j) as f64 / pieces;
            let s1 = (2 * j + 1) as f64 / pieces;
            [point(lerp(a, b, s0)), point(lerp(a, b, s1))]
        })
        .collect()
}

/// The robot's static drawing, sized from its frame, and the builder of every update.
#[derive(Debug, Clone)]
pub struct SceneBuilder {
    robot: Robot,
    /// The frame's smallest side, m: what marker sizes scale with.
    side_m: f64,
    /// The platform box's size, m: the attachment points' extent per axis.
    platform_m: [f64; 3],
}

impl SceneBuilder {
    /// The builder for `robot`.
    pub fn new(robot: &Robot) -> Self {
        let side_m = (0..3)
            .map(|k| robot.frame_max_m[k] - robot.frame_min_m[k])
            .fold(f64::INFINITY, f64::min);
        let platform_m = [0, 1, 2].map(|k| {
            let r = robot
                .attach_m
                .iter()
                .map(|a| a[k].abs())
                .fold(0.0, f64::max);
            (2.0 * r).max(0.01 * side_m)
        });
        Self {
            robot: robot.clone(),
            side_m,
            platform_m,
        }
    }

    /// The robot it draws.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The platform box's size, m.
    pub fn platform_size_m(&self) -> [f64; 3] {
        self.platform_m
    }

    /// The whole scene at wall-clock `stamp_ns` from the newest samples and the trails.
    pub fn update(
        &self,
        latest: &Latest,
        measured: &Trail,
        reference: &Trail,
        stamp_ns: u64,
    ) -> SceneUpdate {
        let stamp = timestamp(stamp_ns);
        let entity = |id: &str| SceneEntity {
            timestamp: Some(stamp),
            frame_id: WORLD_FRAME.into(),
            id: id.into(),
            ..SceneEntity::default()
        };
        let mut entities = Vec::with_capacity(self.robot.n_cables() + 5);
        entities.push(SceneEntity {
            lines: vec![self.frame_edges()],
            spheres: self.anchors(),
            metadata: vec![kv("robot", &self.robot.name)],
            ..entity("frame")
        });
        if let Some(pose) = &latest.pose {
            let pp = platform_pose(pose);
            for (i, (b, a)) in cable_ends(&self.robot, &pp).into_iter().enumerate() {
                entities.push(self.cable(i, b, a, latest, entity(&format!("cable/{i}"))));
            }
            entities.push(SceneEntity {
                cubes: vec![CubePrimitive {
                    pose: Some(FoxPose {
                        position: Some(vector(pose.position_m)),
                        orientation: Some(quaternion(&pp.rotation)),
                    }),
                    size: Some(vector(self.platform_m)),
                    color: Some(Color {
                        r: 0.25,
                        g: 0.55,
                        b: 0.95,
                        a: 0.6,
                    }),
                }],
                metadata: vec![
                    kv("tick", pose.header.tick),
                    kv("seq", pose.header.seq),
                    kv("status", pose.status().map_or("unknown", |s| s.name())),
                ],
                ..entity("platform")
            });
        }
        if let Some(r) = &latest.reference {
            entities.push(SceneEntity {
                spheres: vec![SpherePrimitive {
                    pose: Some(at(r.position_m)),
                    size: Some(vector([0.015 * self.side_m; 3])),
                    color: Some(REFERENCE_COLOUR),
                }],
                metadata: vec![
                    kv("tick", r.header.tick),
                    kv("phase", r.phase().map_or("unknown", |p| p.name())),
                ],
                ..entity("reference")
            });
        }
        for (id, trail, colour, px) in [
            ("trail/measured", measured, MEASURED_TRAIL_COLOUR, 2.0),
            ("trail/reference", reference, REFERENCE_COLOUR, 1.5),
        ] {
            if trail.len() >= 2 {
                let pts = trail.points().map(point).collect();
                entities.push(SceneEntity {
                    lines: vec![line(line_primitive::Type::LineStrip, pts, px, colour)],
                    ..entity(id)
                });
            }
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }

    /// The transform world → platform at the measured pose, stamped `stamp_ns`.
    pub fn transform(&self, pose: &Pose, stamp_ns: u64) -> FrameTransform {
        let pp = platform_pose(pose);
        FrameTransform {
            timestamp: Some(timestamp(stamp_ns)),
            parent_frame_id: WORLD_FRAME.into(),
            child_frame_id: PLATFORM_FRAME.into(),
            translation: Some(vector(pose.position_m)),
            rotation: Some(quaternion(&pp.rotation)),
        }
    }

    fn frame_edges(&self) -> LinePrimitive {
        let (lo, hi) = (self.robot.frame_min_m, self.robot.frame_max_m);
        let corner =
            |c: usize| point([0, 1, 2].map(|k| if c & (1 << k) == 0 { lo[k] } else { hi[k] }));
        let mut pts = Vec::with_capacity(24);
        for c in 0..8usize {
            for bit in [1, 2, 4] {
                if c & bit == 0 {
                    pts.push(corner(c));
                    pts.push(corner(c | bit));
                }
            }
        }
        line(line_primitive::Type::LineList, pts, 1.5, FRAME_COLOUR)
    }

    fn anchors(&self) -> Vec<SpherePrimitive> {
        self.robot
            .anchors_m
            .iter()
            .map(|b| SpherePrimitive {
                pose: Some(at([b.x, b.y, b.z])),
                size: Some(vector([0.02 * self.side_m; 3])),
                color: Some(ANCHOR_COLOUR),
            })
            .collect()
    }

    fn cable(
        &self,
        i: usize,
        b: [f64; 3],
        a: [f64; 3],
        latest: &Latest,
        base: SceneEntity,
    ) -> SceneEntity {
        let (lo, hi) = (self.robot.f_min_n, self.robot.f_max_n);
        let name = self.robot.cable_names.get(i).cloned().unwrap_or_default();
        // The samples carry drives: a cable shows its drive's tension (both cables of a
        // pair on one drum the same).
        let d = self
            .robot
            .drive_cables
            .iter()
            .position(|c| c.contains(&i))
            .unwrap_or(i);
        let measured = latest
            .feedback
            .as_ref()
            .and_then(|f| f.tension_n.get(d).copied());
        let setpoint = latest
            .setpoint
            .as_ref()
            .and_then(|s| s.tension_n.get(d).copied());
        let (prim, label, state) = match measured {
            None => (
                line(
                    line_primitive::Type::LineStrip,
                    vec![point(b), point(a)],
                    1.5,
                    UNKNOWN_COLOUR,
                ),
                format!("{name} – N"),
                "unknown",
            ),
            Some(t) if near_slack(t, lo, hi) => (
                line(
                    line_primitive::Type::LineList,
                    dashes(b, a),
                    1.5,
                    SLACK_COLOUR,
                ),
                format!("{name} {t:.1} N slack"),
                "slack",
            ),
            Some(t) => (
                line(
                    line_primitive::Type::LineStrip,
                    vec![point(b), point(a)],
                    4.0,
                    tension_colour(t, lo, hi),
                ),
                format!("{name} {t:.1} N"),
                "taut",
            ),
        };
        let fmt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        SceneEntity {
            lines: vec![prim],
            texts: vec![TextPrimitive {
                pose: Some(at(lerp(b, a, 0.5))),
                billboard: true,
                font_size: 12.0,
                scale_invariant: true,
                color: Some(Color {
                    r: 1.0,
                    g: 1.0,
                    b: 1.0,
                    a: 1.0,
                }),
                text: label,
            }],
            metadata: vec![
                kv("name", name),
                kv("state", state),
                kv("measured_n", fmt(measured)),
                kv("setpoint_n", fmt(setpoint)),
                kv(
                    "feedback_tick",
                    latest
                        .feedback
                        .as_ref()
                        .map_or(String::new(), |f| f.header.tick.to_string()),
                ),
            ],
            ..base
        }
    }
}

const FRAME_COLOUR: Color = Color {
    r: 0.55,
    g: 0.55,
    b: 0.6,
    a: 1.0,
};
const ANCHOR_COLOUR: Color = Color {
    r: 0.95,
    g: 0.8,
    b: 0.2,
    a: 1.0,
};
const REFERENCE_COLOUR: Color = Color {
    r: 0.2,
    g: 0.9,
    b: 0.3,
    a: 0.9,
};
const MEASURED_TRAIL_COLOUR: Color = Color {
    r: 1.0,
    g: 0.6,
    b: 0.1,
    a: 1.0,
};

#[cfg(test)]
mod tests;
