//! The robot's workspace as a `foxglove.PointCloud` (channel `workspace`): the points
//! `taut workspace` calls feasible, with the same code (`taut_domain::workspace`: the
//! weight plus the default disturbance box, ±2 N and ±0.1 N·m, realisable within
//! [f_min, f_max], no cable or platform contact within the robot's `clearance_mm`, at the
//! identity orientation), on a fixed grid of [`WORKSPACE_GRID_MM`] cells filling the
//! frame.
//!
//! It is computed once, when the view (or the logger's scene) starts, and never per
//! frame. Each point carries `x`, `y`, `z` (float32, m, `world` frame), its capacity
//! margin `margin_n` (float32, N) and a colour (`red`, `green`, `blue`, `alpha`,
//! uint8) on a straight scale by the margin: red at 0 N (the region's edge) to green at
//! the largest margin of the cloud ([`margin_colour`]).

use foxglove::schemas::{
    packed_element_field::NumericType, PackedElementField, PointCloud, Pose as FoxPose,
    Quaternion as FoxQuaternion, Vector3 as FoxVector3,
};
use taut_domain::robot::Robot;
use taut_domain::workspace::{Analyzer, Grid, Settings};

use super::WORLD_FRAME;

/// The grid step of the view's workspace cloud, mm: 50 mm gives about 19 000 points on
/// the lab frame (1.4 × 1.4 × 1.2 m), computed in well under a second.
pub const WORKSPACE_GRID_MM: f64 = 50.0;

/// Bytes per point: x, y, z, margin_n (4 × float32), red, green, blue, alpha (uint8).
pub const POINT_STRIDE: u32 = 20;

/// The workspace cloud and what it was computed from.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkspaceCloud {
    /// The cloud (its timestamp set when sent: [`WorkspaceCloud::at`]).
    pub cloud: PointCloud,
    /// Grid points judged, and feasible (points in the cloud).
    pub judged: usize,
    pub feasible: usize,
    /// The largest margin of a point in the cloud, N (the top of the colour scale).
    pub max_margin_n: f64,
}

impl WorkspaceCloud {
    /// The feasible points of `robot` on a `grid_mm` grid (see the module docs); an
    /// error for a grid `taut workspace` refuses.
    pub fn new(robot: &Robot, grid_mm: f64) -> Result<Self, String> {
        let grid = Grid::new(&robot.frame_min_m, &robot.frame_max_m, grid_mm)?;
        let mut an = Analyzer::new(robot, Settings::default());
        let mut kept: Vec<([f64; 3], f64)> = Vec::new();
        let [nx, ny, nz] = grid.counts;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let p = grid.point(i, j, k);
                    let r = an.classify(&an.pose(p));
                    if r.feasible {
                        kept.push(([p.x, p.y, p.z], r.margin_n));
                    }
                }
            }
        }
        let max_margin_n = kept.iter().map(|k| k.1).fold(0.0, f64::max);
        let mut data = Vec::with_capacity(kept.len() * POINT_STRIDE as usize);
        for (p, m) in &kept {
            for v in [p[0], p[1], p[2], *m] {
                data.extend_from_slice(&(v as f32).to_le_bytes());
            }
            data.extend_from_slice(&margin_colour(*m, max_margin_n));
        }
        let field = |name: &str, offset: u32, t: NumericType| PackedElementField {
            name: name.into(),
            offset,
            r#type: t as i32,
        };
        let cloud = PointCloud {
            timestamp: None,
            frame_id: WORLD_FRAME.into(),
            pose: Some(FoxPose {
                position: Some(FoxVector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                }),
                orientation: Some(FoxQuaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                }),
            }),
            point_stride: POINT_STRIDE,
            fields: vec![
                field("x", 0, NumericType::Float32),
                field("y", 4, NumericType::Float32),
                field("z", 8, NumericType::Float32),
                field("margin_n", 12, NumericType::Float32),
                field("red", 16, NumericType::Uint8),
                field("green", 17, NumericType::Uint8),
                field("blue", 18, NumericType::Uint8),
                field("alpha", 19, NumericType::Uint8),
            ],
            data: data.into(),
        };
        Ok(Self {
            cloud,
            judged: grid.len(),
            feasible: kept.len(),
            max_margin_n,
        })
    }

    /// The cloud stamped `stamp_ns` (wall clock, ns since the epoch).
    pub fn at(&self, stamp_ns: u64) -> PointCloud {
        let mut c = self.cloud.clone();
        c.timestamp = Some(super::timestamp(stamp_ns));
        c
    }
}

/// The colour of a point of margin `m` on a cloud whose largest margin is `max`:
/// u = m / max clamped to [0, 1], (r, g, b, a) = (1 − u, u, 0, 0.8) as bytes.
pub fn margin_colour(m: f64, max: f64) -> [u8; 4] {
    let u = if max > 0.0 {
        (m / max).clamp(0.0, 1.0)
    } else {
        0.0
    };
    [
        ((1.0 - u) * 255.0).round() as u8,
        (u * 255.0).round() as u8,
        0,
        204,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_domain::workspace::sweep;

    fn f32_at(b: &[u8], at: usize) -> f64 {
        f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]) as f64
    }

    /// Contract: the cloud holds exactly the points `taut workspace` counts feasible on
    /// the same grid (same code, same count), each inside the frame with a margin ≥ 0
    /// that the analyzer gives that point again, coloured red at 0 N to green at the
    /// cloud's largest margin. A regression: a cloud that disagrees with `taut
    /// workspace`, or points in mm where the world frame is in m.
    #[test]
    fn the_cloud_is_the_feasible_set_of_taut_workspace_coloured_by_margin() {
        for name in ["lab-6c3d", "lab-8c6d"] {
            let r = Robot::builtin(name).unwrap_or_else(|e| panic!("{e}"));
            let c = WorkspaceCloud::new(&r, 100.0).unwrap_or_else(|e| panic!("{e}"));
            let grid =
                Grid::new(&r.frame_min_m, &r.frame_max_m, 100.0).unwrap_or_else(|e| panic!("{e}"));
            let mut an = Analyzer::new(&r, Settings::default());
            let s = sweep(&mut an, &grid, |_, _| {});
            assert_eq!((c.feasible, c.judged), (s.feasible, s.points), "{name}");
            assert!(c.feasible > 10, "{name}: {}", c.feasible);
            let d = &c.cloud.data;
            assert_eq!(d.len(), c.feasible * POINT_STRIDE as usize);
            for at in (0..d.len()).step_by(POINT_STRIDE as usize) {
                let p = nalgebra::Vector3::new(f32_at(d, at), f32_at(d, at + 4), f32_at(d, at + 8));
                assert!(r.inside_frame(&p), "{name}: {p:?}");
                let m = f32_at(d, at + 12);
                let again = an.evaluate(&an.pose(p.map(|x| x as f32 as f64)));
                assert!(
                    m >= 0.0 && (again.margin_n - m).abs() < 1e-3 * (1.0 + m),
                    "{name}"
                );
                let rgba = &d[at + 16..at + 20];
                assert_eq!(rgba, margin_colour(m, c.max_margin_n), "{name}");
            }
        }
        assert_eq!(margin_colour(0.0, 10.0), [255, 0, 0, 204]);
        assert_eq!(margin_colour(10.0, 10.0), [0, 255, 0, 204]);
        assert_eq!(margin_colour(-1.0, 10.0)[0], 255);
    }
}
