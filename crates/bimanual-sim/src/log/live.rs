//! The live view: the log's topics served over Foxglove's WebSocket protocol (the official
//! `foxglove` SDK) while the run goes, for the Foxglove app to connect to
//! (`ws://127.0.0.1:8765` by default).
//!
//! The writer thread encodes every message once and hands the same bytes to the MCAP file and to
//! the server. A channel nobody subscribes to costs one atomic load per message, so a live run
//! with no client connected runs as fast as one without. A client that connects late is sent the
//! robot description when it subscribes to `/robot_description`; the other topics stream on.

use std::sync::Arc;
use std::time::Duration;

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};

use super::topics::{DESCRIPTION, TOPIC_COUNT, Topic};
use super::{LOG_EPOCH_NS, LogContext};
use crate::error::SimError;

/// Where the live view listens, and whether the run keeps to the wall clock.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    /// Interface to bind: loopback by default, so nothing is exposed beyond this machine.
    pub host: String,
    /// TCP port (0 picks a free one; [`super::RunLog::live_port`] says which).
    pub port: u16,
    /// Pace the run to real time (one simulated second per wall-clock second), so the view
    /// moves as the motion would; otherwise the run goes flat out.
    pub realtime: bool,
}

/// Checks an interface to bind the live view to: `localhost` or an IP address (IPv6 with or
/// without brackets). Host names are refused: resolving one could wait on DNS, and an address
/// says which interface is exposed.
pub fn check_live_host(host: &str) -> Result<(), String> {
    if host == "localhost" {
        return Ok(());
    }
    if let Some(ip) = ip_of(host) {
        // A server listens on one of this machine's own addresses (or all of them).
        let v4_broadcast = matches!(ip, std::net::IpAddr::V4(v4) if v4.is_broadcast());
        if ip.is_multicast() || v4_broadcast {
            return Err(format!(
                "{host:?} is a multicast or broadcast address; a server listens on one of this machine's \
                 addresses, e.g. \"127.0.0.1\" (this machine only) or \"0.0.0.0\" (every interface)"
            ));
        }
        return Ok(());
    }
    Err(format!(
        "expected an IP address such as \"127.0.0.1\" (this machine only), \"0.0.0.0\" (every \
         interface) or \"::1\", or \"localhost\"; got {host:?}"
    ))
}

/// Whether a live view on `host` (checked by [`check_live_host`]) is reachable only from this
/// machine.
pub fn is_loopback_host(host: &str) -> bool {
    host == "localhost" || ip_of(host).is_some_and(|ip| ip.is_loopback())
}

/// The IP address `host` writes, IPv6 with or without brackets.
fn ip_of(host: &str) -> Option<std::net::IpAddr> {
    let bare = host.strip_prefix('[').and_then(|h| h.strip_suffix(']')).unwrap_or(host);
    bare.parse().ok()
}

impl Default for LiveOptions {
    fn default() -> Self {
        LiveOptions {
            host: "127.0.0.1".into(),
            port: 8765,
            realtime: false,
        }
    }
}

/// Sends the robot description to each client as it subscribes to it.
struct SendDescription {
    channel: Arc<RawChannel>,
    message: Vec<u8>,
}

impl ServerListener for SendDescription {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        if channel.id() == self.channel.id() {
            self.channel.log_with_meta_to_sink(
                &self.message,
                PartialMetadata::with_log_time(LOG_EPOCH_NS),
                client.sink_id(),
            );
        }
    }
}

/// The running server and one channel per topic.
/// The live view's channels, as the run thread sees them: a log with no file skips a sample
/// nobody is subscribed to before it is batched, so an unwatched live view costs a check.
pub(super) struct Watchers(Vec<Arc<RawChannel>>);

impl Watchers {
    /// Whether any client is subscribed to any topic now.
    pub(super) fn anyone(&self) -> bool {
        self.0.iter().any(|c| c.has_sinks())
    }
}

pub(super) struct Live {
    channels: [Option<Arc<RawChannel>>; TOPIC_COUNT],
    server: Option<WebSocketServerHandle>,
    port: u16,
    /// Keeps the channels and the server's sink bound together.
    _context: Arc<Context>,
}

impl Live {
    /// Advertises `topics` (with their schemas) and starts the server; fails before the run if
    /// the port cannot be bound.
    pub(super) fn start(
        options: &LiveOptions,
        c: &LogContext,
        topics: &[(Topic, String, Schema)],
        description: Vec<u8>,
    ) -> Result<Live, SimError> {
        let context = Context::new();
        let mut channels: [Option<Arc<RawChannel>>; TOPIC_COUNT] = Default::default();
        for (topic, name, schema) in topics {
            let encoding = if *topic == DESCRIPTION { "ros1" } else { "protobuf" };
            let channel = context
                .channel_builder(name.as_str())
                .message_encoding(encoding)
                .schema(schema.clone())
                .build_raw()
                .map_err(|e| SimError::Log(format!("the live view cannot advertise {name}: {e}")))?;
            channels[topic.index()] = Some(channel);
        }
        let listener = SendDescription {
            channel: channels[DESCRIPTION.index()]
                .clone()
                .ok_or_else(|| SimError::Log("the live view needs /robot_description".into()))?,
            message: description,
        };
        let server = WebSocketServer::new()
            .name(format!(
                "bimanual {} ({})",
                env!("CARGO_PKG_VERSION"),
                c.metadata.get("scenario").map_or("run", String::as_str)
            ))
            .bind(options.host.as_str(), options.port)
            .context(&context)
            .listener(Arc::new(listener))
            .start_blocking()
            .map_err(|e| {
                let hint = if e.to_string().to_lowercase().contains("address already in use") {
                    "; the port is taken: pick another live port (0 picks a free one)"
                } else {
                    ""
                };
                SimError::Log(format!(
                    "the live view cannot listen on {}:{} ({e}){hint}",
                    options.host, options.port
                ))
            })?;
        Ok(Live {
            channels,
            port: server.port(),
            server: Some(server),
            _context: context,
        })
    }

    pub(super) fn port(&self) -> u16 {
        self.port
    }

    /// Whether a client subscribes to `topic` now.
    pub(super) fn wants(&self, topic: Topic) -> bool {
        self.channels[topic.index()].as_ref().is_some_and(|ch| ch.has_sinks())
    }

    /// Publishes one message to whoever subscribes to `topic` (nobody: nothing is done).
    /// A handle the run thread keeps to ask whether anyone is subscribed (see [`Watchers`]).
    pub(super) fn watchers(&self) -> Watchers {
        Watchers(self.channels.iter().flatten().cloned().collect())
    }

    pub(super) fn send(&self, topic: Topic, t_ns: u64, data: &[u8]) {
        if let Some(ch) = &self.channels[topic.index()]
            && ch.has_sinks()
        {
            ch.log_with_meta(data, PartialMetadata::with_log_time(t_ns));
        }
    }
}

/// How long the end of a run waits, while a client is connected, for the messages already
/// queued for it to go out: the SDK's `stop` closes every connection at once, dropping what is
/// queued, so a viewer would otherwise freeze on a state before the run's last.
const DRAIN_GRACE: Duration = Duration::from_millis(300);
/// How long a connection may take to close after the run ends before its server task is
/// aborted: the SDK's close handshake has no timeout, and a client that stopped reading would
/// keep the connection (and its queued messages) for as long as the process lives.
const CLOSE_TIMEOUT: Duration = Duration::from_secs(2);

impl Drop for Live {
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            if server.client_count() > 0 {
                std::thread::sleep(DRAIN_GRACE);
            }
            // The port is released at once; the connections close in the background, and
            // dropping the handle after the timeout aborts the tasks of those that have not
            // (if the thread cannot start, the handle is dropped, and they are aborted, now).
            let closing = server.stop();
            let _ = std::thread::Builder::new()
                .name("bimanual-live-close".into())
                .spawn(move || {
                    std::thread::sleep(CLOSE_TIMEOUT);
                    drop(closing);
                });
        }
    }
}
