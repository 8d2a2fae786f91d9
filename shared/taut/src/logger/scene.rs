//! The 3D scene in the log: the `scene` channel (`foxglove.SceneUpdate`) and the
//! `transform` channel (world → platform, `foxglove.FrameTransform`), protobuf with
//! Foxglove's well-known schema names, written by the logger's writer thread from the
//! samples it logs, with the same model and scene builder the live view serves
//! ([`taut_view::ViewModel`]). A recorded run then replays in Foxglove's 3D panel as it
//! looked live.
//!
//! The model sees every `pose`, `reference`, `drive/feedback`, `tension` and `health`
//! sample as it is written (a copy, and a trail point at most every 1/60 s); a scene and
//! a transform are built and written when [`SceneTap::period_ns`] of receive time has
//! passed since the last ones, stamped with the wall-clock time the log gives that
//! receive time.
//!
//! The workspace cloud (`workspace`, `foxglove.PointCloud`, the live view's
//! [`WorkspaceCloud`] on its fixed grid) is computed once when the tap is made and
//! written once, with the first scene.

use std::any::Any;

use taut_core::msg::{DriveFeedback, Health, Pose, Reference, TensionSetpoint};
use taut_domain::robot::Robot;
use taut_log::logsink::Tap;
use taut_log::mcaplog::{ChannelId, LogError, McapLog, RawSchema};
use taut_view::channels::encode_proto;
use taut_view::foxglove::Encode;
use taut_view::scene::{WorkspaceCloud, WORKSPACE_GRID_MM};
use taut_view::{Input, Stream, ViewModel, ViewSettings};

/// The scene's default rate in the log, Hz: the live view's default rate.
pub const SCENE_HZ: f64 = 30.0;

/// The highest scene rate, Hz: the live view's highest.
pub const MAX_SCENE_HZ: f64 = 60.0;

/// Writes the scene and the transform into the log (see the module docs).
pub struct SceneTap {
    model: ViewModel,
    scene: ChannelId,
    transform: ChannelId,
    period_ns: u64,
    /// Receive time at which the next scene is due (`None`: at the first sample).
    next_ns: Option<u64>,
    /// Scenes written (the scene and transform messages' sequence).
    written: u32,
    buf: Vec<u8>,
    /// The workspace channel and cloud, until written (`None` after, or without one).
    workspace: Option<(ChannelId, WorkspaceCloud)>,
}

impl SceneTap {
    /// Registers the `scene` and `transform` channels in `log` and draws `robot` at
    /// `rate_hz` (in (0, [`MAX_SCENE_HZ`]]).
    pub fn new(log: &mut McapLog, robot: &Robot, rate_hz: f64) -> Result<Self, LogError> {
        let scene = log.raw_channel(Stream::Scene.spec().topic, &raw_schema(Stream::Scene))?;
        let transform = log.raw_channel(
            Stream::Transform.spec().topic,
            &raw_schema(Stream::Transform),
        )?;
        let workspace = match WorkspaceCloud::new(robot, WORKSPACE_GRID_MM) {
            Ok(c) => {
                let spec = Stream::Workspace.spec();
                Some((
                    log.raw_channel(spec.topic, &raw_schema(Stream::Workspace))?,
                    c,
                ))
            }
            Err(e) => {
                eprintln!("logger: the log holds no workspace cloud: {e}");
                None
            }
        };
        Ok(Self {
            workspace,
            model: ViewModel::new(robot, ViewSettings::default()),
            scene,
            transform,
            period_ns: (1e9 / rate_hz.clamp(f64::MIN_POSITIVE, MAX_SCENE_HZ)) as u64,
            next_ns: None,
            written: 0,
            buf: Vec::with_capacity(32 * 1024),
        })
    }

    /// Receive time between two scenes, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Builds and writes the scene (and the transform, once there is a pose) at
    /// monotonic `t_ns`.
    fn write(&mut self, log: &mut McapLog, t_ns: u64) -> Result<(), LogError> {
        let stamp = log.wall_ns(t_ns);
        if let Some((ch, cloud)) = self.workspace.take() {
            self.buf.clear();
            encode(&cloud.at(stamp), &mut self.buf, log, Stream::Workspace)?;
            log.write_raw(ch, &self.buf, t_ns, 0)?;
        }
        self.buf.clear();
        encode(&self.model.scene(stamp), &mut self.buf, log, Stream::Scene)?;
        log.write_raw(self.scene, &self.buf, t_ns, self.written)?;
        if let Some(tf) = self.model.transform(stamp) {
            self.buf.clear();
            encode(&tf, &mut self.buf, log, Stream::Transform)?;
            log.write_raw(self.transform, &self.buf, t_ns, self.written)?;
        }
        self.written = self.written.wrapping_add(1);
        Ok(())
    }
}

impl Tap for SceneTap {
    fn sample(&mut self, log: &mut McapLog, sample: &dyn Any, t_ns: u64) -> Result<(), LogError> {
        if let Some(input) = input_of(sample) {
            self.model.observe(&input);
        }
        let due = *self.next_ns.get_or_insert(t_ns);
        if t_ns < due {
            return Ok(());
        }
        // The next one period on; a period after this one if the writer fell behind
        // (never a burst of the missed ones).
        let next = due + self.period_ns;
        self.next_ns = Some(if next <= t_ns {
            t_ns + self.period_ns
        } else {
            next
        });
        self.write(log, t_ns)
    }
}

/// The sample as one of the view's inputs, if it is one.
fn input_of(sample: &dyn Any) -> Option<Input> {
    if let Some(p) = sample.downcast_ref::<Pose>() {
        return Some(Input::Pose(*p));
    }
    if let Some(r) = sample.downcast_ref::<Reference>() {
        return Some(Input::Reference(*r));
    }
    if let Some(f) = sample.downcast_ref::<DriveFeedback>() {
        return Some(Input::Feedback(*f));
    }
    if let Some(s) = sample.downcast_ref::<TensionSetpoint>() {
        return Some(Input::Setpoint(*s));
    }
    sample.downcast_ref::<Health>().map(|h| Input::Health(*h))
}

/// The log's schema of one of the view's protobuf channels.
fn raw_schema(stream: Stream) -> RawSchema {
    let spec = stream.spec();
    RawSchema {
        name: spec.schema_name.into(),
        encoding: spec.schema_encoding.into(),
        data: stream.schema_data(),
        message_encoding: spec.message_encoding.into(),
    }
}

/// Appends the protobuf bytes of `msg`; a failure (never for a message into memory) is
/// a write error of the log.
fn encode<T: Encode>(
    msg: &T,
    out: &mut Vec<u8>,
    log: &McapLog,
    stream: Stream,
) -> Result<(), LogError> {
    encode_proto(msg, out).map_err(|e| LogError::EncodeMessage {
        path: log.path().to_path_buf(),
        topic: stream.spec().topic.to_string(),
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_log::runlog::RunLog;

    /// Contract: one scene (and one transform, once there is a pose) per period of
    /// receive time, the first at the first sample; after a stall of the writer, one
    /// scene, never the missed ones in a burst; the workspace cloud exactly once. A regression: a scene per sample (the
    /// log's size and the writer's CPU grow with the sample rate), or a burst of 60
    /// scenes at once after a 2 s stall.
    #[test]
    fn scenes_follow_the_receive_time_at_the_rate_without_bursts() {
        let dir = std::env::temp_dir().join(format!("taut-scene-{}", std::process::id()));
        let path = dir.join("run.mcap");
        let mut log = McapLog::create(&path, &[]).unwrap();
        let robot = Robot::lab_default().unwrap();
        let mut tap = SceneTap::new(&mut log, &robot, SCENE_HZ).unwrap();
        assert_eq!(tap.period_ns(), 33_333_333);
        let mut pose = Pose::default();
        pose.position_m = [0.0, 0.0, 0.45];
        pose.orientation_xyzw = [0.0, 0.0, 0.0, 1.0];
        let t0 = 1_000_000_000u64;
        // 1 s of 1 kHz samples: scenes at 0, 1/30, ..., 29/30 s.
        for i in 0..1000u64 {
            tap.sample(&mut log, &pose, t0 + i * 1_000_000).unwrap();
        }
        // A 2 s stall, then 100 ms of samples: one scene at once, then one at 1/30 and
        // one at 2/30 s after it.
        for i in 0..100u64 {
            tap.sample(&mut log, &pose, t0 + 3_000_000_000 + i * 1_000_000)
                .unwrap();
        }
        // Samples the view does not draw from count for the timing too.
        tap.sample(
            &mut log,
            &taut_core::msg::Truth::default(),
            t0 + 3_200_000_000,
        )
        .unwrap();
        log.finish().unwrap();
        let read = RunLog::read(&path).unwrap();
        assert_eq!(read.messages.get("scene"), Some(&(30 + 3 + 1)));
        assert_eq!(read.messages.get("transform"), Some(&(30 + 3 + 1)));
        let schemas: Vec<&str> = read.foreign.iter().map(|c| c.schema.as_str()).collect();
        assert_eq!(
            schemas,
            [
                "foxglove.SceneUpdate",
                "foxglove.FrameTransform",
                "foxglove.PointCloud"
            ]
        );
        // The workspace cloud once, with the first scene: never per scene.
        assert_eq!(read.messages.get("workspace"), Some(&1));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
