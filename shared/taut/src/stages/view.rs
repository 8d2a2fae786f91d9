//! The live view (`taut-view`): the robot in Foxglove while it runs.
//!
//! The stage only subscribes, and none of its inputs wakes it
//! ([`crate::exec::Ports::input_unwoken`]): it draws at its own rate (default
//! [`DEFAULT_VIEW_RATE_HZ`], at most [`MAX_VIEW_RATE_HZ`]) from its own deadline, and on
//! each wake the driver hands it what arrived meanwhile, of which it keeps the newest
//! of each topic and the trails ([`taut_view::ViewModel`]). Its subscriptions take the
//! topics' default depth (2): a sample that arrives while it waits may overwrite an
//! older one, never hold its publisher back (publishers never block). So the view never
//! touches the control path's timing: it is never in the lockstep handshake, it runs at
//! the normal scheduling policy (its launch-file entry says `sched = "other"`), and
//! nothing of the control loop waits on it.
//!
//! Each frame goes to a [`FrameSink`]: the WebSocket server ([`serve`]), which builds
//! nothing for a channel no client subscribes to. A frame that comes late is not caught
//! up (the next one is a period after it): a view never bursts. A view with no server
//! (`None`: its ports all taken) keeps running and beating, drawing nothing: its process
//! must never take the run down.

use crate::exec::Ports;
use crate::msg::{LauncherRequest, LauncherResponse, NodeState, RequestKind};
use crate::stage::{Clock, Context, Stage, StageError};
use crate::topics;
use std::sync::Arc;
use taut_view::channels::{encode_json, encode_proto};
use taut_view::control::{self, Forward, InFlight};
use taut_view::scene::{WorkspaceCloud, WORKSPACE_GRID_MM};
use taut_view::server::{LiveServer, ServerSettings};
use taut_view::{FrameSink, Input, Stream, ViewModel, ViewSettings};

/// The view's rate unless told otherwise, Hz: Foxglove's panels redraw at about this.
pub const DEFAULT_VIEW_RATE_HZ: f64 = 30.0;
/// The fastest the view draws, Hz: more is not seen on a screen and costs CPU.
pub const MAX_VIEW_RATE_HZ: f64 = 60.0;
/// The slowest the view draws, Hz.
pub const MIN_VIEW_RATE_HZ: f64 = 1.0;

/// Checks a view rate; the error is the reason, for a message that names the flag.
pub fn check_view_rate(hz: f64) -> Result<f64, String> {
    if hz.is_finite() && (MIN_VIEW_RATE_HZ..=MAX_VIEW_RATE_HZ).contains(&hz) {
        return Ok(hz);
    }
    Err(format!(
        "must be from {MIN_VIEW_RATE_HZ} to {MAX_VIEW_RATE_HZ} Hz, got {hz}: a screen shows \
         no more than 60 frames a second, and each costs the view CPU (the control rate \
         is not the view's)"
    ))
}

/// Reads a `--bind` address; the error is the reason.
pub fn parse_bind(s: &str) -> Result<std::net::SocketAddr, String> {
    s.parse().map_err(|e| {
        format!(
            "{s}: {e} (an IP address and a port, e.g. {})",
            taut_view::server::DEFAULT_BIND
        )
    })
}

/// The view's ports: every topic it draws from, none of them waking it.
pub fn ports() -> Ports<Input, ()> {
    Ports::new()
        .input_unwoken(&topics::POSE, Input::Pose)
        .input_unwoken(&topics::REFERENCE, Input::Reference)
        .input_unwoken(&topics::DRIVE_FEEDBACK, Input::Feedback)
        .input_unwoken(&topics::TENSION, Input::Setpoint)
        .input_unwoken(&topics::HEALTH, Input::Health)
}

/// The view's clock: its own rate, started now (it keeps no tick of its own).
pub fn clock(rate_hz: f64) -> Clock {
    Clock {
        rate_hz,
        lockstep: false,
        started_ns: crate::timing::now_ns(),
    }
}

/// Counters of what the view drew, for its log line at the end and the tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Drawn {
    /// Frames (deadlines) handled.
    pub frames: u64,
    /// Scenes built and sent (only while a client subscribes).
    pub scenes: u64,
    /// Messages sent on every channel.
    pub messages: u64,
}

/// The view's stage over the sink `S`.
#[derive(Debug)]
pub struct ViewStage<S: FrameSink> {
    model: ViewModel,
    sink: S,
    period_ns: u64,
    next_ns: u64,
    /// Wall clock minus monotonic clock, ns: turns the driver's monotonic time into the
    /// wall-clock stamps Foxglove shows.
    wall_offset_ns: u64,
    buf: Vec<u8>,
    drawn: Drawn,
    /// The workspace cloud, computed once ([`workspace`]); `None`: none.
    workspace: Option<WorkspaceCloud>,
    /// When the cloud was last sent (`None`: not since a client last subscribed).
    workspace_sent_ns: Option<u64>,
}

/// The workspace cloud is sent again after this, ns, while a client subscribes: the
/// SDK keeps no latched message, so a client that subscribes late has it within 1 s.
pub const WORKSPACE_RESEND_NS: u64 = 1_000_000_000;

/// The workspace cloud of `robot` on the fixed [`WORKSPACE_GRID_MM`] grid, computed
/// now (once, at start; it says how long it took), or `None`, saying why.
pub fn workspace(robot: &crate::robot::Robot) -> Option<WorkspaceCloud> {
    let t0 = std::time::Instant::now();
    match WorkspaceCloud::new(robot, WORKSPACE_GRID_MM) {
        Ok(c) => {
            eprintln!(
                "view: workspace of {}: {} feasible of {} points on a {WORKSPACE_GRID_MM} mm \
                 grid, margin up to {:.1} N ({:.0} ms)",
                robot.name,
                c.feasible,
                c.judged,
                c.max_margin_n,
                t0.elapsed().as_secs_f64() * 1e3
            );
            Some(c)
        }
        Err(e) => {
            eprintln!("view: no workspace cloud: {e}");
            None
        }
    }
}

impl std::fmt::Display for Drawn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} frames, {} scenes, {} messages sent",
            self.frames, self.scenes, self.messages
        )
    }
}

impl<S: FrameSink> ViewStage<S> {
    /// A view of `model` at `rate_hz` (checked with [`check_view_rate`]) into `sink`;
    /// `wall_offset_ns` is the wall clock minus the monotonic clock.
    pub fn new(model: ViewModel, rate_hz: f64, sink: S, wall_offset_ns: u64) -> Self {
        Self {
            model,
            sink,
            period_ns: crate::timing::period_ns(rate_hz),
            next_ns: 0,
            wall_offset_ns,
            buf: Vec::with_capacity(16 * 1024),
            drawn: Drawn::default(),
            workspace: None,
            workspace_sent_ns: None,
        }
    }

    /// The view with the workspace cloud `cloud` on the `workspace` channel.
    pub fn with_workspace(mut self, cloud: Option<WorkspaceCloud>) -> Self {
        self.workspace = cloud;
        self
    }

    /// What it drew so far.
    pub fn drawn(&self) -> Drawn {
        self.drawn
    }

    /// Its sink.
    pub fn sink(&self) -> &S {
        &self.sink
    }

    /// Sends one frame: each channel someone reads, built now.
    fn frame(&mut self, now_ns: u64) {
        let stamp = now_ns.saturating_add(self.wall_offset_ns);
        let m = &self.model;
        let buf = &mut self.buf;
        for stream in Stream::ALL {
            if !self.sink.wants(stream) {
                if stream == Stream::Workspace {
                    self.workspace_sent_ns = None;
                }
                continue;
            }
            buf.clear();
            let encoded = match stream {
                Stream::Scene => encode_proto(&m.scene(stamp), buf),
                Stream::Transform => match m.transform(stamp) {
                    Some(t) => encode_proto(&t, buf),
                    None => continue,
                },
                Stream::Error => match m.error() {
                    Some(e) => encode_json(&e, buf),
                    None => continue,
                },
                Stream::Tensions => encode_json(&m.tensions(), buf),
                Stream::Latency => encode_json(&m.latency(), buf),
                Stream::Nodes => encode_json(&m.nodes(now_ns), buf),
                Stream::Workspace => match (&self.workspace, self.workspace_sent_ns) {
                    (Some(c), None) => encode_proto(&c.at(stamp), buf),
                    (Some(c), Some(t)) if now_ns >= t + WORKSPACE_RESEND_NS => {
                        encode_proto(&c.at(stamp), buf)
                    }
                    _ => continue,
                },
            };
            if let Err(e) = encoded {
                eprintln!("view: {e}");
                continue;
            }
            self.sink.publish(stream, buf, stamp);
            if stream == Stream::Workspace {
                self.workspace_sent_ns = Some(now_ns);
            }
            self.drawn.messages += 1;
            if stream == Stream::Scene {
                self.drawn.scenes += 1;
            }
        }
    }
}

impl<S: FrameSink> Stage for ViewStage<S> {
    type In = Input;
    type Out = ();

    fn start(&mut self, cx: &mut Context<()>) -> Result<(), StageError> {
        cx.set_state(NodeState::Running);
        self.next_ns = cx.now_ns() + self.period_ns;
        cx.wake_at(self.next_ns);
        Ok(())
    }

    fn step(&mut self, input: Input, _cx: &mut Context<()>) -> Result<(), StageError> {
        self.model.observe(&input);
        Ok(())
    }

    fn on_deadline(&mut self, cx: &mut Context<()>) -> Result<(), StageError> {
        let now = cx.now_ns();
        self.frame(now);
        self.drawn.frames += 1;
        cx.count_tick();
        // The next frame a period after this one's due time; a late one is not caught up.
        self.next_ns += self.period_ns;
        if self.next_ns <= now {
            self.next_ns = now + self.period_ns;
        }
        cx.wake_at(self.next_ns);
        Ok(())
    }
}

/// Forwards the view's service calls to the launcher on `prefix`
/// ([`crate::request::ask_until_done`], as the `taut` commands do).
struct ToLauncher {
    prefix: String,
}

impl Forward for ToLauncher {
    fn forward(&self, req: LauncherRequest) -> Result<LauncherResponse, String> {
        // A stop's first answer: the ordered stop ends this process before its `Done`.
        if req.kind() == Ok(RequestKind::Stop) {
            let within = std::time::Duration::from_secs_f64(crate::timing::REQUEST_ANSWER_S);
            return crate::request::ask(&self.prefix, req, within).map_err(|e| e.to_string());
        }
        // As long as the command of the same name waits at most.
        let max_wait_s = match req.kind() {
            Ok(RequestKind::Swap) => 120.0,
            _ => 60.0,
        };
        crate::request::ask_until_done(&self.prefix, req, max_wait_s, |_| {})
            .map_err(|e| e.to_string())
    }
}

/// Starts the view's server on `settings.bind` (the next port up when it is taken),
/// with the control services when `control` (their calls counted in `in_flight`), and
/// says where it listens in the line a launcher picks up
/// ([`taut_view::server::LISTENING_LINE`]). `None`, said plainly, when no server could
/// start: the view then runs on without one.
pub fn serve(
    settings: &ServerSettings,
    control: bool,
    prefix: &str,
    in_flight: &InFlight,
) -> Option<LiveServer> {
    let forward: Arc<dyn Forward> = Arc::new(ToLauncher {
        prefix: prefix.to_string(),
    });
    let services = || match control {
        true => control::services(forward.clone(), in_flight),
        false => Vec::new(),
    };
    match LiveServer::start(settings, &services) {
        Ok(server) => {
            let at = server.listening();
            if at.moved() {
                eprintln!(
                    "view: {} is in use (another taut up's view?); took port {} instead",
                    at.asked,
                    at.addr.port()
                );
            }
            let ctl = match control {
                true => {
                    "; control ON: anyone who can reach this port can go, hold, arm, stop \
                     and swap"
                }
                false => "",
            };
            println!(
                "{}{} (Foxglove: Open connection, Foxglove WebSocket){ctl}",
                taut_view::server::LISTENING_LINE,
                at.url()
            );
            Some(server)
        }
        Err(e) => {
            eprintln!("view: no view for this run: {e}; the run goes on without it");
            None
        }
    }
}

/// The view's model of `robot` with the default trails.
pub fn model(robot: &crate::robot::Robot) -> ViewModel {
    ViewModel::new(robot, ViewSettings::default())
}

#[cfg(test)]
mod tests;
