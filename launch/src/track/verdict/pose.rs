//! Whether the tracked platform is where the robot can hold it: the pose `taut up
//! --idle` would arm and hold. A stream read in the wrong units (metres read as mm
//! shrink every pose to within a millimetre of the origin, still inside the frame's
//! box), a swapped axis or a wrong origin puts a hanging platform somewhere no tension
//! vector holds it, or tilts it past anything a cable robot at rest shows.

use taut::msg::{Pose, PoseStatus};
use taut::robot::Robot;
use taut::stages::mocap::fk::pose_of;
use taut::workspace::{Analyzer, Limit, Settings};

/// Largest tilt of the tracked platform, deg (the angle between its z axis and the
/// frame's): a platform at rest hangs within a few degrees of level; 90° or 180° is a
/// swapped or flipped axis (`--axes`), or a rigid body defined with another orientation
/// in the tracker.
pub const MAX_TILT_DEG: f64 = 30.0;

/// The tilt of `q` (x, y, z, w), deg.
fn tilt_deg(q: [f64; 4]) -> f64 {
    let [x, y, ..] = q;
    let n = q.iter().map(|v| v * v).sum::<f64>();
    if n < 0.25 {
        return 0.0; // no orientation in the stream
    }
    // R[2][2] of the (normalised) quaternion.
    let r22 = 1.0 - 2.0 * (x * x + y * y) / n;
    r22.clamp(-1.0, 1.0).acos().to_degrees()
}

/// The no-go of the newest valid pose of `poses` on `robot`, if it has one: its kind
/// (`tilted`, `not_holdable`) and why, in words with the flags to check.
pub fn problem(robot: &Robot, poses: &[Pose]) -> Option<(&'static str, String)> {
    let p = poses
        .iter()
        .rev()
        .find(|p| p.status() == Ok(PoseStatus::Valid))?;
    let [x, y, z] = p.position_m;
    let tilt = tilt_deg(p.orientation_xyzw);
    if tilt > MAX_TILT_DEG {
        return Some((
            "tilted",
            format!(
                "the platform at x {x:+.3} y {y:+.3} z {z:+.3} m is tilted {tilt:.0}° (more than {MAX_TILT_DEG}° from level): check --axes, and the rigid body's orientation in the tracker"
            ),
        ));
    }
    let pose = pose_of(p);
    let settings = Settings {
        rotation: if robot.control_dof == 6 {
            pose.rotation
        } else {
            nalgebra::UnitQuaternion::identity()
        },
        ..Settings::default()
    };
    let mut a = Analyzer::new(robot, settings);
    let r = a.evaluate(&pose);
    if r.feasible {
        return None;
    }
    let why = match r.limit {
        Limit::Wrench => format!(
            "no cable tensions within {} .. {} N hold the platform there against its weight and ±2 N (capacity margin {:.1} N)",
            robot.f_min_n, robot.f_max_n, r.margin_n
        ),
        Limit::Frame => "the platform would touch the frame".to_string(),
        Limit::CableCable => "two cables would touch".to_string(),
        Limit::CableBody => "a cable would run into the platform".to_string(),
        Limit::None => return None,
    };
    Some((
        "not_holdable",
        format!(
            "the pose x {x:+.3} y {y:+.3} z {z:+.3} m is outside the robot's workspace ({why}); `taut up --idle` would arm and hold it there. Check --units (a stream in metres read as mm shrinks every pose to the origin), --axes and --offset-m; a platform resting on a stand below the workspace must be lifted onto its cables first"
        ),
    ))
}
