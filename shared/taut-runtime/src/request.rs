//! The request channel into a running `taut up`: an iceoryx2 request-response service
//! under the run's prefix ([`taut_core::topics::LAUNCHER`]), so that a command (`taut stop`
//! today; `taut swap`, `taut status`, `taut arm`, `taut go`, `taut hold` later) asks the
//! launcher to act and gets an answer. The launcher stays the only publisher of
//! `system/command`: a client never commands the set itself.
//!
//! - [`Server`]: the launcher's side. Attach [`Server::listener`] to the WaitSet it
//!   blocks on; a client's request wakes it (the client notifies the event service of
//!   the request's name after sending). [`Server::receive`] takes the requests,
//!   [`Server::respond`] answers one and wakes the clients.
//! - [`Client`]: the command's side, a few lines per command: [`Client::open`],
//!   [`Client::send`], [`Client::wait`] (blocks on the response event, bounded).
//!   [`ask`] does all three for a request answered once.
//!
//! A prefix with no running `taut up` is told apart from a slow one at once: the
//! service does not exist, or no server is connected to it ([`RequestError::NotRunning`]).
//! Opening a client cleans the shared memory of dead nodes first, so the server of a
//! `taut up` killed with `kill -9` does not count as running.

use crate::node::Wire;
use core::time::Duration;
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client as IoxClient;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server as IoxServer;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::server::ServerCreateError;
use std::time::Instant;
use taut_core::msg::{LauncherRequest, LauncherResponse};
use taut_core::topics::{RequestService, LAUNCHER};

type Req = LauncherRequest;
type Resp = LauncherResponse;
type Factory = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    Wire<Req>,
    (),
    Wire<Resp>,
    (),
>;

/// What went wrong on the request channel. Every variant names the prefix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    /// No `taut up` serves requests on this prefix.
    #[error("no `taut up` is running on prefix `{prefix}`")]
    NotRunning { prefix: String },
    /// A second launcher on the prefix: the channel has its one server.
    #[error("prefix `{prefix}` already has a launcher answering requests")]
    ServerTaken { prefix: String },
    /// The launcher did not answer in time.
    #[error("prefix `{prefix}`: no answer from `taut up` within {waited_s:.1} s ({what})")]
    Timeout {
        prefix: String,
        waited_s: f64,
        what: String,
    },
    /// The launcher ended the request without the answer the client waited for.
    #[error("prefix `{prefix}`: `taut up` closed the request without answering ({what})")]
    Closed { prefix: String, what: String },
    /// The channel could not be set up or used (iceoryx2's reason).
    #[error("prefix `{prefix}`: request channel: {reason}")]
    Channel { prefix: String, reason: String },
}

/// iceoryx2's config for one taut prefix: the node runtime's own
/// ([`crate::node::iceoryx_config`]), so both find each other's services and dead-node
/// cleanup covers both.
fn iceoryx_config(prefix: &str) -> Result<Config, String> {
    crate::node::validate_prefix(prefix).map_err(|e| e.to_string())?;
    crate::node::iceoryx_config(prefix).map_err(|e| e.to_string())
}

/// The iceoryx2 node and the services of the channel, shared by both sides.
struct Channel {
    prefix: String,
    node: Node<ipc::Service>,
}

impl Channel {
    fn open(prefix: &str, role: &str) -> Result<Self, RequestError> {
        let err = |reason: String| RequestError::Channel {
            prefix: prefix.to_string(),
            reason,
        };
        set_log_level_from_env_or(LogLevel::Warn);
        let config = iceoryx_config(prefix).map_err(err)?;
        crate::node::note_used(prefix);
        let name = NodeName::new(role).map_err(|e| err(format!("node name: {e:?}")))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err(format!("node: {e:?}")))?;
        Ok(Self {
            prefix: prefix.to_string(),
            node,
        })
    }

    fn err(&self, reason: String) -> RequestError {
        RequestError::Channel {
            prefix: self.prefix.clone(),
            reason,
        }
    }

    fn name(&self, below: &str) -> Result<ServiceName, RequestError> {
        ServiceName::new(&format!("{}/{below}", self.prefix))
            .map_err(|e| self.err(format!("service name `{below}`: {e:?}")))
    }

    fn builder(
        &self,
        s: &RequestService<Req, Resp>,
    ) -> Result<
        iceoryx2::service::builder::request_response::Builder<
            Wire<Req>,
            (),
            Wire<Resp>,
            (),
            ipc::Service,
        >,
        RequestError,
    > {
        Ok(self
            .node
            .service_builder(&self.name(s.name)?)
            .request_response::<Wire<Req>, Wire<Resp>>()
            .max_servers(s.max_servers)
            .max_clients(s.max_clients)
            .max_active_requests_per_client(s.max_active_requests_per_client)
            .max_response_buffer_size(s.max_response_buffer)
            .enable_fire_and_forget_requests(false))
    }

    fn event(
        &self,
        below: &str,
        s: &RequestService<Req, Resp>,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, RequestError>
    {
        self.node
            .service_builder(&self.name(below)?)
            .event()
            .max_notifiers(s.max_clients + s.max_servers + 1)
            .max_listeners(s.max_clients + s.max_servers + 1)
            .open_or_create()
            .map_err(|e| self.err(format!("event service `{below}`: {e:?}")))
    }
}

/// The launcher's side of the channel.
pub struct Server {
    channel: Channel,
    server: IoxServer<ipc::Service, Wire<Req>, (), Wire<Resp>, ()>,
    wake_me: Listener<ipc::Service>,
    wake_clients: Notifier<ipc::Service>,
    _service: Factory,
}

impl core::fmt::Debug for Server {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "request::Server({})", self.channel.prefix)
    }
}

/// A request received by the [`Server`], to be answered with [`Server::respond`] (once or
/// more; dropping it ends the request for the client).
pub struct Incoming {
    active: ActiveRequest<ipc::Service, Wire<Req>, (), Wire<Resp>, ()>,
    request: Req,
}

impl core::fmt::Debug for Incoming {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "Incoming({:?}, id {})",
            self.request.kind(),
            self.request.id
        )
    }
}

impl Incoming {
    /// The request as sent.
    pub fn request(&self) -> &Req {
        &self.request
    }
}

impl Server {
    /// Opens the channel on `prefix` as its one server.
    pub fn create(prefix: &str) -> Result<Self, RequestError> {
        let channel = Channel::open(prefix, "launcher-requests")?;
        let service = channel
            .builder(&LAUNCHER)?
            .open_or_create()
            .map_err(|e| channel.err(format!("service: {e:?}")))?;
        let server = service.server_builder().create().map_err(|e| match e {
            ServerCreateError::ExceedsMaxSupportedServers => RequestError::ServerTaken {
                prefix: prefix.to_string(),
            },
            other => channel.err(format!("server: {other:?}")),
        })?;
        let wake_me = channel
            .event(LAUNCHER.name, &LAUNCHER)?
            .listener_builder()
            .create()
            .map_err(|e| channel.err(format!("listener: {e:?}")))?;
        let wake_clients = channel
            .event(LAUNCHER.response_event, &LAUNCHER)?
            .notifier_builder()
            .create()
            .map_err(|e| channel.err(format!("notifier: {e:?}")))?;
        Ok(Self {
            channel,
            server,
            wake_me,
            wake_clients,
            _service: service,
        })
    }

    /// The listener a client's request wakes: attach it to the WaitSet the launcher
    /// blocks on, and call [`Server::receive`] when it fires.
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.wake_me
    }

    /// Consumes the wake-ups, then returns the oldest pending request (`None` when
    /// there is none). Call until `None`.
    pub fn receive(&self) -> Result<Option<Incoming>, RequestError> {
        self.wake_me
            .try_wait(|_| {})
            .map_err(|e| self.channel.err(format!("listener: {e:?}")))?;
        match self.server.receive() {
            Ok(Some(active)) => {
                let request = active.payload().0;
                Ok(Some(Incoming { active, request }))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(self.channel.err(format!("receive: {e:?}"))),
        }
    }

    /// Waits, at most `timeout`, until the client of `to` has let go of it (it read its
    /// last answer): the launcher calls this before it exits, so a final answer is
    /// never lost with the launcher's memory. True if the client let go.
    pub fn linger(&self, to: &Incoming, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while to.active.is_connected() {
            let left = timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                return false;
            }
            // The client wakes us when it lets go ([`Client::done`]).
            if self.wake_me.timed_wait(|_| {}, left).is_err() {
                return false;
            }
        }
        true
    }

    /// Sends `response` to the client of `to` and wakes it.
    pub fn respond(&self, to: &Incoming, response: Resp) -> Result<(), RequestError> {
        to.active
            .send_copy(Wire(response))
            .map_err(|e| self.channel.err(format!("respond: {e:?}")))?;
        self.wake_clients
            .notify()
            .map_err(|e| self.channel.err(format!("notify: {e:?}")))?;
        Ok(())
    }
}

/// A command's side of the channel.
pub struct Client {
    channel: Channel,
    client: IoxClient<ipc::Service, Wire<Req>, (), Wire<Resp>, ()>,
    wake_server: Notifier<ipc::Service>,
    woken: Listener<ipc::Service>,
    _service: Factory,
}

impl core::fmt::Debug for Client {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "request::Client({})", self.channel.prefix)
    }
}

/// A request in flight: its answers arrive through [`Client::wait`].
pub struct Pending {
    pending: PendingResponse<ipc::Service, Wire<Req>, (), Wire<Resp>, ()>,
    kind: String,
}

impl core::fmt::Debug for Pending {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "Pending({})", self.kind)
    }
}

impl Client {
    /// Opens the channel of the `taut up` running on `prefix`;
    /// [`RequestError::NotRunning`] when there is none.
    pub fn open(prefix: &str) -> Result<Self, RequestError> {
        let channel = Channel::open(prefix, "request-client")?;
        let not_running = || RequestError::NotRunning {
            prefix: prefix.to_string(),
        };
        let service = match channel.builder(&LAUNCHER)?.open() {
            Ok(s) => s,
            Err(RequestResponseOpenError::DoesNotExist) => return Err(not_running()),
            Err(e) => return Err(channel.err(format!("service: {e:?}"))),
        };
        let client = service
            .client_builder()
            .create()
            .map_err(|e| channel.err(format!("client: {e:?}")))?;
        let woken = channel
            .event(LAUNCHER.response_event, &LAUNCHER)?
            .listener_builder()
            .create()
            .map_err(|e| channel.err(format!("listener: {e:?}")))?;
        let wake_server = channel
            .event(LAUNCHER.name, &LAUNCHER)?
            .notifier_builder()
            .create()
            .map_err(|e| channel.err(format!("notifier: {e:?}")))?;
        Ok(Self {
            channel,
            client,
            wake_server,
            woken,
            _service: service,
        })
    }

    /// Sends `request` and wakes the launcher. [`RequestError::NotRunning`] when no
    /// launcher is connected to receive it.
    pub fn send(&self, request: Req) -> Result<Pending, RequestError> {
        let kind = match request.kind() {
            Ok(k) => format!("{k:?}").to_lowercase(),
            Err(e) => e.to_string(),
        };
        let pending = self
            .client
            .send_copy(Wire(request))
            .map_err(|e| self.channel.err(format!("send: {e:?}")))?;
        if pending.number_of_server_connections() == 0 {
            return Err(RequestError::NotRunning {
                prefix: self.channel.prefix.clone(),
            });
        }
        self.wake_server
            .notify()
            .map_err(|e| self.channel.err(format!("notify: {e:?}")))?;
        Ok(Pending { pending, kind })
    }

    /// Blocks until the next answer to `pending` arrives, at most `timeout`.
    pub fn wait(&self, pending: &Pending, timeout: Duration) -> Result<Resp, RequestError> {
        let t0 = Instant::now();
        loop {
            match pending.pending.receive() {
                Ok(Some(r)) => return Ok(r.payload().0),
                Ok(None) => {}
                Err(e) => return Err(self.channel.err(format!("receive: {e:?}"))),
            }
            if !pending.pending.is_connected() {
                return Err(RequestError::Closed {
                    prefix: self.channel.prefix.clone(),
                    what: pending.kind.clone(),
                });
            }
            let left = timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                return Err(RequestError::Timeout {
                    prefix: self.channel.prefix.clone(),
                    waited_s: timeout.as_secs_f64(),
                    what: pending.kind.clone(),
                });
            }
            // Blocks on the response event; any server's answer wakes every client, so a
            // wake-up for another client's request just loops.
            self.woken
                .timed_wait(|_| {}, left)
                .map_err(|e| self.channel.err(format!("wait: {e:?}")))?;
        }
    }
}

impl Client {
    /// Lets go of a request once its last answer is read, and tells the launcher (which
    /// may be waiting for that before it exits, [`Server::linger`]).
    pub fn done(&self, pending: Pending) {
        drop(pending);
        let _ = self.wake_server.notify();
    }
}

/// Sends `request` to the `taut up` on `prefix` and returns its first answer, waiting
/// at most `timeout`.
pub fn ask(prefix: &str, request: Req, timeout: Duration) -> Result<Resp, RequestError> {
    let client = Client::open(prefix)?;
    let pending = client.send(request)?;
    let answer = client.wait(&pending, timeout);
    client.done(pending);
    answer
}

/// Sends `request` to the `taut up` on `prefix` and returns its last answer: the
/// first comes within [`taut_core::timing::REQUEST_ANSWER_S`]; when it is `Accepted`
/// (the launcher acts and answers again once done), `on_accepted` sees it and the
/// final answer is awaited for as long as the first one said (its `value`, s, at most
/// `max_wait_s`) plus the answer bound.
pub fn ask_until_done(
    prefix: &str,
    request: Req,
    max_wait_s: f64,
    on_accepted: impl FnOnce(&Resp),
) -> Result<Resp, RequestError> {
    let answer_s = taut_core::timing::REQUEST_ANSWER_S;
    let client = Client::open(prefix)?;
    let pending = client.send(request)?;
    let first = client.wait(&pending, Duration::from_secs_f64(answer_s));
    let last = match first {
        Ok(r) if r.status() == Ok(taut_core::msg::ResponseStatus::Accepted) => {
            on_accepted(&r);
            let bound = r.value.clamp(0.0, max_wait_s) + answer_s;
            client.wait(&pending, Duration::from_secs_f64(bound))
        }
        other => other,
    };
    client.done(pending);
    last
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_core::msg::{RequestKind, ResponseStatus};

    type Res = Result<(), Box<dyn std::error::Error>>;

    fn prefix(tag: &str) -> String {
        format!("rq{}{tag}", std::process::id())
    }

    #[test]
    fn a_prefix_without_a_launcher_is_not_running() {
        let p = prefix("none");
        let e = ask(
            &p,
            LauncherRequest::new(RequestKind::Stop, 1),
            Duration::from_secs(1),
        );
        assert_eq!(e, Err(RequestError::NotRunning { prefix: p }));
    }

    #[test]
    fn a_request_is_answered_twice_and_a_second_server_is_refused() -> Res {
        let p = prefix("two");
        let server = Server::create(&p)?;
        assert_eq!(
            Server::create(&p).err(),
            Some(RequestError::ServerTaken { prefix: p.clone() })
        );
        let t = std::thread::spawn({
            let p = p.clone();
            move || -> Result<(Resp, Resp), RequestError> {
                let c = Client::open(&p)?;
                let pending = c.send(LauncherRequest::new(RequestKind::Stop, 42))?;
                let first = c.wait(&pending, Duration::from_secs(10))?;
                let second = c.wait(&pending, Duration::from_secs(10))?;
                Ok((first, second))
            }
        });
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| format!("{e:?}"))?;
        let _guard = ws
            .attach_notification(server.listener())
            .map_err(|e| format!("{e:?}"))?;
        let t0 = Instant::now();
        let incoming = loop {
            ws.wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                Duration::from_secs(10),
            )
            .map_err(|e| format!("{e:?}"))?;
            if let Some(i) = server.receive()? {
                break i;
            }
            assert!(t0.elapsed() < Duration::from_secs(20), "no request");
        };
        assert_eq!(incoming.request().kind(), Ok(RequestKind::Stop));
        assert_eq!(incoming.request().client_pid, std::process::id());
        let req = *incoming.request();
        server.respond(
            &incoming,
            Resp::to(&req, ResponseStatus::Accepted, "stopping"),
        )?;
        server.respond(&incoming, Resp::to(&req, ResponseStatus::Done, "stopped"))?;
        let (a, b) = t.join().map_err(|_| "client thread panicked")??;
        assert_eq!(a.id, 42);
        assert_eq!(a.status(), Ok(ResponseStatus::Accepted));
        assert_eq!(a.text(), "stopping");
        assert_eq!(b.status(), Ok(ResponseStatus::Done));
        assert_eq!(b.text(), "stopped");
        Ok(())
    }

    #[test]
    fn a_request_the_server_drops_unanswered_is_closed_not_awaited_for_ever() -> Res {
        let p = prefix("drop");
        let server = Server::create(&p)?;
        let c = Client::open(&p)?;
        let pending = c.send(LauncherRequest::new(RequestKind::Status, 1))?;
        let mut got = None;
        for _ in 0..500 {
            got = server.receive()?;
            if got.is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(got.is_some(), "the request never reached the server");
        drop(got);
        let e = c.wait(&pending, Duration::from_secs(10));
        assert!(matches!(e, Err(RequestError::Closed { .. })), "{e:?}");
        Ok(())
    }
}
