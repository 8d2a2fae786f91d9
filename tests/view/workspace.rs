//! The workspace cloud on the view's `workspace` channel (`foxglove.PointCloud`): what
//! a real client receives against `taut workspace` on the same grid, a late client, and
//! the cloud in the log.

use super::client::{runtime, Client, Frame};
use super::view_url;
use std::time::Duration;
use taut::robot::Robot;
use taut::view::foxglove::schemas::PointCloud;
use taut::view::foxglove::Decode;
use taut::view::scene::{margin_colour, POINT_STRIDE, WORKSPACE_GRID_MM};
use taut_tests::{run_taut, run_to_end, Scratch};

/// The next cloud of subscription `sub` within `within`.
async fn cloud(c: &mut Client, sub: u32, within: Duration) -> Result<PointCloud, String> {
    loop {
        if let Frame::Data {
            sub_id, payload, ..
        } = c.next(within).await?
        {
            if sub_id == sub {
                return PointCloud::decode(payload.as_slice()).map_err(|e| e.to_string());
            }
        }
    }
}

fn f32_at(b: &[u8], at: usize) -> f64 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]) as f64
}

/// Contract: a client subscribed to `workspace` receives a `foxglove.PointCloud` in the
/// `world` frame with as many points as `taut workspace` counts feasible on the view's
/// fixed grid, each inside the frame with a margin ≥ 0 and its colour by that margin; a
/// client that subscribes later receives it too (re-sent while subscribed); the log
/// holds it once. A regression: a cloud only the first client sees, one that disagrees
/// with `taut workspace`, or one rebuilt per frame.
#[test]
fn a_client_receives_the_feasible_workspace_coloured_by_margin_and_a_late_one_too(
) -> Result<(), String> {
    let dir = Scratch::new("view-ws")?;
    let grid = format!("{WORKSPACE_GRID_MM}");
    let args: Vec<String> = [
        "workspace",
        "--robot",
        "lab-6c3d",
        "--grid-mm",
        &grid,
        "--json",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let ws = run_taut(&args, &dir.dir)?.json()?;
    let feasible = ws["feasible"].as_u64().ok_or("no feasible count")? as usize;
    let robot = Robot::builtin("lab-6c3d").map_err(|e| e.to_string())?;
    let mut got = (0usize, 0usize);
    let ended = run_to_end(
        "viewws",
        &["--robot", "lab-6c3d", "--duration", "5"],
        |live| {
            let url = view_url(live.dir)?;
            runtime()?.block_on(async {
                let mut a = Client::connect(&url).await?;
                let id = a.channel_by_topic("workspace")?;
                a.subscribe(7, id).await?;
                let c = cloud(&mut a, 7, Duration::from_secs(10)).await?;
                if c.frame_id != "world" || c.point_stride != POINT_STRIDE {
                    return Err(format!("frame {} stride {}", c.frame_id, c.point_stride));
                }
                let names: Vec<&str> = c.fields.iter().map(|f| f.name.as_str()).collect();
                if names != ["x", "y", "z", "margin_n", "red", "green", "blue", "alpha"] {
                    return Err(format!("fields {names:?}"));
                }
                let d = &c.data;
                let n = d.len() / POINT_STRIDE as usize;
                let mut max = 0.0f64;
                for at in (0..d.len()).step_by(POINT_STRIDE as usize) {
                    max = max.max(f32_at(d, at + 12));
                }
                for at in (0..d.len()).step_by(POINT_STRIDE as usize) {
                    let p = [f32_at(d, at), f32_at(d, at + 4), f32_at(d, at + 8)];
                    let m = f32_at(d, at + 12);
                    let inside =
                        (0..3).all(|k| p[k] > robot.frame_min_m[k] && p[k] < robot.frame_max_m[k]);
                    if !inside || m < 0.0 {
                        return Err(format!("point {p:?} margin {m}"));
                    }
                    let want = margin_colour(m, max);
                    let rgba = &d[at + 16..at + 20];
                    if rgba.iter().zip(want).any(|(x, y)| x.abs_diff(y) > 1) {
                        return Err(format!("colour {rgba:?} for {m} N of {max}: {want:?}"));
                    }
                }
                let mut b = Client::connect(&url).await?;
                let id = b.channel_by_topic("workspace")?;
                b.subscribe(8, id).await?;
                let late = cloud(&mut b, 8, Duration::from_secs(5)).await?;
                got = (n, late.data.len() / POINT_STRIDE as usize);
                Ok(())
            })
        },
    )?;
    ended.succeeded()?;
    assert_eq!(
        got,
        (feasible, feasible),
        "view vs taut workspace at {grid} mm"
    );
    let log = ended.log()?;
    assert_eq!(
        log.messages.get("workspace"),
        Some(&1),
        "{:?}",
        log.messages
    );
    Ok(())
}
