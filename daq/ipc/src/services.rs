//! Opening the daemon's iceoryx2 services, for the daemon and for the tools,
//! with the same settings on both sides.

use iceoryx2::port::client::Client;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};

use super::payload::{Command, ConfigText, Event, Health, Reply, TickState};
use daq_core::check::ConfigError;

/// Settings of the IPC services (`[ipc]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// Prefix of every service name.
    pub prefix: String,
    /// iceoryx2's root folder for its service files (under systemd: the
    /// unit's RuntimeDirectory). Empty: this user's, `/tmp/iceoryx2-<uid>`
    /// ([`crate::root::default_root`]).
    pub root: String,
    /// Largest buffer a state subscriber may ask for, samples (1024 = 1 s).
    pub state_buffer: usize,
    /// Most subscribers per service.
    pub max_subscribers: usize,
    /// Most command clients.
    pub max_clients: usize,
    /// Events a subscriber gets on connecting (the latest ones).
    pub events_history: usize,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self {
            prefix: "rig/".into(),
            root: String::new(),
            state_buffer: 1024,
            max_subscribers: 8,
            max_clients: 8,
            events_history: 16,
        }
    }
}

impl IpcConfig {
    /// The prefix as service names use it: with a trailing `/`.
    pub fn prefix_dir(&self) -> String {
        if self.prefix.ends_with('/') {
            self.prefix.clone()
        } else {
            format!("{}/", self.prefix)
        }
    }

    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        ConfigError::range(
            "ipc.prefix",
            !self.prefix.is_empty()
                && self.prefix.len() <= 200
                && self
                    .prefix
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "/_-.".contains(c))
                && self
                    .prefix
                    .split('/')
                    .enumerate()
                    .all(|(i, part)| !part.starts_with('.') && (!part.is_empty() || i > 0)),
            "a non-empty name of letters, digits and / _ - . (at most 200), its parts not starting with `.` and not with `/` (e.g. `rig/` or `lab/rig-a/`)",
            self.prefix.as_str(),
        )?;
        ConfigError::range(
            "ipc.root",
            self.root.is_empty() || self.root.starts_with('/'),
            "an absolute folder, or empty for this user's default, /tmp/iceoryx2-<uid>",
            self.root.as_str(),
        )?;
        let socket = super::stop::socket_path(self);
        // The prefix's room under this root: `<root>/<prefix>stop.sock`.
        let room = super::stop::SOCKET_PATH_MAX as i64
            - super::root::root_dir(self).as_os_str().len() as i64
            - 1
            - "stop.sock".len() as i64;
        ConfigError::require(
            // Under the default root the prefix is what is too long.
            if self.root.is_empty() {
                "ipc.prefix"
            } else {
                "ipc.root"
            },
            socket.as_os_str().len() <= super::stop::SOCKET_PATH_MAX,
            &format!(
                "a root and prefix short enough for the stop socket's path, at most {} bytes (a Unix socket's limit); {} is {}: under the root {} a prefix has at most {} bytes, its trailing / included",
                super::stop::SOCKET_PATH_MAX,
                socket.display(),
                socket.as_os_str().len(),
                super::root::root_dir(self).display(),
                room.max(0)
            ),
        )?;
        ConfigError::range(
            "ipc.state_buffer",
            (1..=STATE_BUFFER_MAX).contains(&self.state_buffer),
            &format!(
                "1 to {STATE_BUFFER_MAX} samples (32.8 s at 1 kHz, a whole test run in lockstep; with loop.lock_memory far less, see max_subscribers)"
            ),
            self.state_buffer,
        )?;
        ConfigError::range(
            "ipc.max_subscribers",
            (1..=SUBSCRIBERS_MAX).contains(&self.max_subscribers),
            &format!(
                "1 to {SUBSCRIBERS_MAX} (each subscriber costs a buffer in every service's shared segment)"
            ),
            self.max_subscribers,
        )?;
        ConfigError::range(
            "ipc.max_clients",
            (1..=CLIENTS_MAX).contains(&self.max_clients),
            &format!(
                "1 to {CLIENTS_MAX} (each command client costs 4 request slots in the command service)"
            ),
            self.max_clients,
        )?;
        ConfigError::range(
            "ipc.events_history",
            self.events_history <= EVENTS_BUFFER,
            &format!(
                "0 to {EVENTS_BUFFER} events (an events subscriber's buffer holds {EVENTS_BUFFER})"
            ),
            self.events_history,
        )
    }

    /// With `loop.lock_memory`, mlockall pins every segment the daemon
    /// maps: the state service's, `max_subscribers x (state_buffer + 2) + 2`
    /// slots of 276 B ([`slot_bytes`]), must stay within
    /// [`LOCKED_STATE_SLOTS`] slots (4.5 MB; the default 8 x 1024 is 2.3 MB).
    pub fn validate_locked(&self) -> Result<(), ConfigError> {
        let subscribers = self.max_subscribers.max(1);
        let most = (LOCKED_STATE_SLOTS / subscribers).saturating_sub(2);
        ConfigError::range(
            "ipc.state_buffer",
            self.state_buffer <= most,
            &format!(
                "at most {most} samples with ipc.max_subscribers = {subscribers} and loop.lock_memory = true (the state segment, max_subscribers x (state_buffer + 2) slots of {} B, is pinned in RAM: at most {LOCKED_STATE_SLOTS} slots, {:.1} MB)",
                slot_bytes::<TickState>(),
                (LOCKED_STATE_SLOTS * slot_bytes::<TickState>()) as f64 / 1e6
            ),
            self.state_buffer,
        )
    }

    /// The shared memory the daemon's services take, bytes: each
    /// publish-subscribe service `max_subscribers x (buffer + 2) + history +
    /// 2` slots (iceoryx2 0.10's own count), plus the command service's
    /// request and response slots (3.9 MB with the defaults).
    pub fn shared_memory_bytes(&self) -> usize {
        let n = self.max_subscribers;
        let pubsub = |slot: usize, buffer: usize, history: usize| {
            (n * (buffer + BORROWED) + history + LOANED) * slot
        };
        pubsub(slot_bytes::<TickState>(), self.state_buffer, 0)
            + pubsub(slot_bytes::<Health>(), HEALTH_BUFFER, 1)
            + pubsub(slot_bytes::<Event>(), EVENTS_BUFFER, self.events_history)
            + pubsub(slot_bytes::<ConfigText>(), CONFIG_BUFFER, 1)
            + self.max_clients
                * COMMAND_REQUESTS
                * (slot_bytes::<Command>() + slot_bytes::<Reply>())
    }
}

/// Largest `[ipc] state_buffer`, samples (32.8 s at 1 kHz).
pub const STATE_BUFFER_MAX: usize = 32_768;
/// Largest `[ipc] max_subscribers`.
pub const SUBSCRIBERS_MAX: usize = 16;
/// Largest `[ipc] max_clients`.
pub const CLIENTS_MAX: usize = 16;
/// The state service's slots, at most, when memory is locked: twice the
/// default's (8 x (1024 + 2)), 4.5 MB.
pub const LOCKED_STATE_SLOTS: usize = 16 * (1024 + BORROWED);
/// The events service's subscriber buffer, samples (the builder's and
/// the memory figure's).
const EVENTS_BUFFER: usize = 1024;
/// The health service's subscriber buffer, samples.
const HEALTH_BUFFER: usize = 64;
/// The configuration service's subscriber buffer, samples.
const CONFIG_BUFFER: usize = 2;
/// Samples a subscriber may hold borrowed (iceoryx2 0.10's default).
const BORROWED: usize = 2;
/// Samples a publisher may hold loaned.
const LOANED: usize = 2;
/// Requests in flight per command client.
const COMMAND_REQUESTS: usize = 4;

/// One sample's slot in an iceoryx2 0.10 segment, bytes: the payload, its
/// header and the allocator's bookkeeping (52 B, measured: the state
/// segment of the default configuration is 2266110 B for 8210 slots).
pub const fn slot_bytes<T>() -> usize {
    size_of::<T>() + 52
}

/// An IPC set-up failure, naming the service.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{what}: {reason}")]
pub struct IpcError {
    /// The service or port.
    pub what: String,
    /// iceoryx2's reason.
    pub reason: String,
}

fn fail(what: impl Into<String>) -> impl FnOnce(String) -> IpcError {
    let what = what.into();
    move |reason| IpcError { what, reason }
}

/// The full name of service `leaf` under the configured prefix.
/// A prefix without its trailing `/` gets one (`--ipc-prefix lab` names
/// `lab/state`, not `labstate`).
pub fn service_name(config: &IpcConfig, leaf: &str) -> String {
    format!("{}{leaf}", config.prefix_dir())
}

fn name(config: &IpcConfig, leaf: &str) -> Result<ServiceName, IpcError> {
    let full = service_name(config, leaf);
    ServiceName::new(&full).map_err(|e| fail(format!("service name {full}"))(format!("{e:?}")))
}

/// An iceoryx2 node for this process, under the configured root, with
/// iceoryx2's own signal handling off (the daemon handles SIGINT/SIGTERM)
/// and its log quiet but for errors.
pub fn node(config: &IpcConfig, node_name: &str) -> Result<Node<ipc::Service>, IpcError> {
    set_log_level(LogLevel::Error);
    let mut ice = Config::global_config().clone();
    // Always told: iceoryx2's own default root (and an iceoryx2.toml's)
    // is every user's, ours is this user's.
    let root_dir = super::root::root_dir(config);
    let root = Path::new(root_dir.as_os_str().as_encoded_bytes())
        .map_err(|e| fail("ipc.root")(format!("{e:?}")))?;
    ice.global.set_root_path(&root);
    let node_name = NodeName::new(node_name).map_err(|e| fail("node name")(format!("{e:?}")))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&ice)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| fail("iceoryx2 node")(super::root::explain(config, &format!("{e:?}"))))?;
    // A daemon killed earlier leaves its ports registered: remove them so
    // that the single-publisher services admit the new one.
    let _ = Node::<ipc::Service>::list(&ice, |state| {
        if let NodeState::Dead(dead) = state {
            let _ = dead.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
    Ok(node)
}

type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

fn state_service(node: &Node<ipc::Service>, c: &IpcConfig) -> Result<PubSub<TickState>, IpcError> {
    node.service_builder(&name(c, "state")?)
        .publish_subscribe::<TickState>()
        .max_publishers(1)
        .max_subscribers(c.max_subscribers)
        .subscriber_max_buffer_size(c.state_buffer)
        .history_size(0)
        // No overwrite: a full subscriber buffer either drops the new tick
        // for that subscriber (timer and device pacing) or makes the
        // publisher wait (lockstep); see [`Delivery`].
        .enable_safe_overflow(false)
        .open_or_create()
        .map_err(|e| fail(service_name(c, "state"))(open_reason(c, &format!("{e:?}"))))
}

/// iceoryx2's reason for not opening a service, with what to do about a
/// service that another process created with other settings.
fn open_reason(c: &IpcConfig, reason: &str) -> String {
    if reason.contains("DoesNotSupport") || reason.contains("Incompatible") {
        format!(
            "{reason}: it exists with settings other than these ([ipc] prefix {}, max_subscribers {}, state_buffer {}); a tool needs the daemon's own [ipc] (give it daqd's --config), and if no daqd runs on this prefix, another process created it: stop that process, or start daqd first",
            c.prefix, c.max_subscribers, c.state_buffer
        )
    } else {
        reason.to_owned()
    }
}

/// iceoryx2's reason for not creating a subscriber, with what to do when
/// every subscriber slot of the service is taken.
fn subscriber_reason(c: &IpcConfig, reason: String) -> String {
    if reason.contains("ExceedsMaxSupportedSubscribers") {
        format!(
            "{reason}: all {} subscriber slots ([ipc] max_subscribers) are taken by other subscribers (each daq-log, daq-monitor, daq-foxglove, daqctl and daqd --record holds one); stop one, or raise max_subscribers in the daemon's configuration; `daqctl disarm` needs no slot (it uses the stop socket)",
            c.max_subscribers
        )
    } else {
        reason
    }
}

/// How the state publisher delivers a tick to a subscriber whose buffer is
/// full.
#[derive(Debug, Clone)]
pub enum Delivery {
    /// Drop the tick for that subscriber (its sequence numbers show the
    /// gap): timer and device pacing, where the loop never waits.
    Discard,
    /// Wait until the subscriber has room: lockstep, where nothing is late
    /// and so nothing may be dropped. A subscriber that stops reading holds
    /// the publisher (and so the simulation) until it reads again or the
    /// flag is set (the daemon stops and gives up on it): from then a tick
    /// that finds its buffer full is dropped for it, so that what follows
    /// (the stop event above all) is still published.
    Wait(std::sync::Arc<std::sync::atomic::AtomicBool>),
}

fn health_service(node: &Node<ipc::Service>, c: &IpcConfig) -> Result<PubSub<Health>, IpcError> {
    node.service_builder(&name(c, "health")?)
        .publish_subscribe::<Health>()
        .max_publishers(1)
        .max_subscribers(c.max_subscribers)
        .subscriber_max_buffer_size(HEALTH_BUFFER)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| fail(service_name(c, "health"))(open_reason(c, &format!("{e:?}"))))
}

fn events_service(node: &Node<ipc::Service>, c: &IpcConfig) -> Result<PubSub<Event>, IpcError> {
    node.service_builder(&name(c, "events")?)
        .publish_subscribe::<Event>()
        .max_publishers(1)
        .max_subscribers(c.max_subscribers)
        .subscriber_max_buffer_size(EVENTS_BUFFER)
        .history_size(c.events_history)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| fail(service_name(c, "events"))(open_reason(c, &format!("{e:?}"))))
}

fn config_service(
    node: &Node<ipc::Service>,
    c: &IpcConfig,
) -> Result<PubSub<ConfigText>, IpcError> {
    node.service_builder(&name(c, "config")?)
        .publish_subscribe::<ConfigText>()
        .max_publishers(1)
        .max_subscribers(c.max_subscribers)
        .subscriber_max_buffer_size(CONFIG_BUFFER)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| fail(service_name(c, "config"))(open_reason(c, &format!("{e:?}"))))
}

type ReqRes = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    Command,
    (),
    Reply,
    (),
>;

fn command_service(node: &Node<ipc::Service>, c: &IpcConfig) -> Result<ReqRes, IpcError> {
    node.service_builder(&name(c, "command")?)
        .request_response::<Command, Reply>()
        .max_servers(1)
        .max_clients(c.max_clients)
        .max_active_requests_per_client(COMMAND_REQUESTS)
        .open_or_create()
        .map_err(|e| fail(service_name(c, "command"))(open_reason(c, &format!("{e:?}"))))
}

/// Refuses a service that exists with settings other than the daemon's:
/// another process created it (a subscriber that used `open_or_create`, or
/// one that means to publish beside the daemon).
fn ours<T: std::fmt::Debug + ZeroCopySend>(
    factory: &PubSub<T>,
    c: &IpcConfig,
    leaf: &str,
    buffer: usize,
    history: usize,
) -> Result<(), IpcError> {
    let s = factory.static_config();
    let found = (
        s.max_publishers(),
        s.max_subscribers(),
        s.subscriber_max_buffer_size(),
        s.history_size(),
    );
    let expected = (1, c.max_subscribers, buffer, history);
    if found == expected {
        return Ok(());
    }
    Err(IpcError {
        what: service_name(c, leaf),
        reason: format!(
            "exists with settings that are not this daemon's (publishers, subscribers, buffer, history: {found:?}, expected {expected:?}): another process created it; stop what holds it, or use another [ipc] prefix"
        ),
    })
}

/// The daemon's publishers, created on the loop's thread.
#[derive(Debug)]
pub struct Services {
    /// Tick state, every tick.
    pub state: Publisher<ipc::Service, TickState, ()>,
    /// Health, once a second.
    pub health: Publisher<ipc::Service, Health, ()>,
    /// Events.
    pub events: Publisher<ipc::Service, Event, ()>,
    /// The effective configuration.
    pub config: Publisher<ipc::Service, ConfigText, ()>,
    state_factory: PubSub<TickState>,
}

impl Services {
    /// Lets subscribers that joined since the last call get their history
    /// (the configuration, the latest health, the recent events): a
    /// publisher looks for new subscribers only when asked or when it sends.
    pub fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.config.update_connections();
        let _ = self.health.update_connections();
        let _ = self.events.update_connections();
    }

    /// Creates the three publish-subscribe services and their single
    /// publishers; a second daemon on the same prefix is refused here.
    pub fn create(
        node: &Node<ipc::Service>,
        c: &IpcConfig,
        delivery: Delivery,
    ) -> Result<Self, IpcError> {
        let state_factory = state_service(node, c)?;
        let health_factory = health_service(node, c)?;
        let events_factory = events_service(node, c)?;
        let config_factory = config_service(node, c)?;
        ours(&state_factory, c, "state", c.state_buffer, 0)?;
        ours(&health_factory, c, "health", HEALTH_BUFFER, 1)?;
        ours(
            &events_factory,
            c,
            "events",
            EVENTS_BUFFER,
            c.events_history,
        )?;
        ours(&config_factory, c, "config", CONFIG_BUFFER, 1)?;
        let publisher = |what: String| {
            move |e: String| IpcError {
                what,
                reason: if e.contains("ExceedsMaxSupportedPublishers") {
                    "already has its publisher: is another daqd running on this prefix?".into()
                } else {
                    e
                },
            }
        };
        let builder = state_factory.publisher_builder().max_loaned_samples(LOANED);
        let builder = match delivery {
            Delivery::Discard => builder.backpressure_strategy(BackpressureStrategy::DiscardData),
            Delivery::Wait(give_up) => builder
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                // Polled while it waits for a full subscriber's room.
                .set_backpressure_handler(move |_: &iceoryx2::port::BackpressureInfo| {
                    if give_up.load(std::sync::atomic::Ordering::Relaxed) {
                        iceoryx2::port::BackpressureAction::DiscardData
                    } else {
                        iceoryx2::port::BackpressureAction::Retry
                    }
                }),
        };
        let state = builder
            .create()
            .map_err(|e| publisher(service_name(c, "state"))(format!("{e:?}")))?;
        let health = health_factory
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| publisher(service_name(c, "health"))(format!("{e:?}")))?;
        let events = events_factory
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| publisher(service_name(c, "events"))(format!("{e:?}")))?;
        let config = config_factory
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| publisher(service_name(c, "config"))(format!("{e:?}")))?;
        Ok(Self {
            state,
            health,
            events,
            config,
            state_factory,
        })
    }

    /// How many subscribers the state service has now.
    pub fn state_subscribers(&self) -> usize {
        self.state_factory.dynamic_config().number_of_subscribers()
    }
}

/// What subscribes to the tick state.
pub type StateSubscriber = Subscriber<ipc::Service, TickState, ()>;

/// A subscriber to the tick state with a buffer of `buffer` samples.
pub fn open_state_subscriber(
    node: &Node<ipc::Service>,
    c: &IpcConfig,
    buffer: usize,
) -> Result<StateSubscriber, IpcError> {
    state_service(node, c)?
        .subscriber_builder()
        .buffer_size(buffer.min(c.state_buffer))
        .create()
        .map_err(|e| fail(service_name(c, "state"))(subscriber_reason(c, format!("{e:?}"))))
}

/// What subscribes to the health reports.
pub type HealthSubscriber = Subscriber<ipc::Service, Health, ()>;

/// A subscriber to the daemon's announced configuration.
pub type ConfigSubscriber = Subscriber<ipc::Service, ConfigText, ()>;

/// A subscriber to the health reports.
pub fn open_health_subscriber(
    node: &Node<ipc::Service>,
    c: &IpcConfig,
) -> Result<HealthSubscriber, IpcError> {
    health_service(node, c)?
        .subscriber_builder()
        .create()
        .map_err(|e| fail(service_name(c, "health"))(subscriber_reason(c, format!("{e:?}"))))
}

/// A subscriber to the events (it receives the latest few on connecting).
pub fn open_events_subscriber(
    node: &Node<ipc::Service>,
    c: &IpcConfig,
) -> Result<Subscriber<ipc::Service, Event, ()>, IpcError> {
    events_service(node, c)?
        .subscriber_builder()
        .history_request(c.events_history)
        .create()
        .map_err(|e| fail(service_name(c, "events"))(subscriber_reason(c, format!("{e:?}"))))
}

/// A subscriber to the daemon's configuration (it receives the latest on
/// connecting).
pub fn open_config_subscriber(
    node: &Node<ipc::Service>,
    c: &IpcConfig,
) -> Result<ConfigSubscriber, IpcError> {
    config_service(node, c)?
        .subscriber_builder()
        .history_request(1)
        .create()
        .map_err(|e| fail(service_name(c, "config"))(subscriber_reason(c, format!("{e:?}"))))
}

/// The daemon's configuration as it announced it on `subscriber` (see
/// [`open_config_subscriber`]): the first announcement that `parse` takes,
/// waiting up to `wait` (a new subscriber gets the latest within a tenth of
/// a second); `None` if none comes by then. The configuration's own type
/// lives above this crate: `daq::receive_config` parses it as a `Config`.
pub fn receive_announced<T>(
    subscriber: &ConfigSubscriber,
    wait: std::time::Duration,
    mut parse: impl FnMut(&str) -> Option<T>,
) -> Option<T> {
    let deadline = std::time::Instant::now() + wait;
    loop {
        if let Ok(Some(sample)) = subscriber.receive() {
            if let Some(config) = parse(&sample.payload().toml()) {
                return Some(config);
            }
        } else if std::time::Instant::now() >= deadline {
            return None;
        } else {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }
}

/// The command server (the daemon's housekeeping thread holds it).
pub fn command_server(
    node: &Node<ipc::Service>,
    c: &IpcConfig,
) -> Result<Server<ipc::Service, Command, (), Reply, ()>, IpcError> {
    command_service(node, c)?
        .server_builder()
        .create()
        .map_err(|e| fail(service_name(c, "command"))(format!("{e:?}")))
}

/// A command client.
pub fn command_client(node: &Node<ipc::Service>, c: &IpcConfig) -> Result<CommandClient, IpcError> {
    command_service(node, c)?
        .client_builder()
        .create()
        .map_err(|e| fail(service_name(c, "command"))(format!("{e:?}")))
}

/// A client of the command service.
pub type CommandClient = Client<ipc::Service, Command, (), Reply, ()>;

/// How often a request that reached no server (the daemon is starting)
/// is sent again.
const RESEND_UNSERVED: std::time::Duration = std::time::Duration::from_millis(50);

/// Sends `command` and waits up to `timeout` for the daemon's reply; a
/// request that reached no server (a daemon still starting) is sent again
/// every [`RESEND_UNSERVED`] within the same `timeout`.
pub fn request(
    client: &CommandClient,
    command: Command,
    timeout: std::time::Duration,
) -> Result<Reply, String> {
    let send = || {
        client
            .send_copy(command)
            .map_err(|e| format!("cannot send the command: {e:?}"))
    };
    let mut pending = send()?;
    let mut sent = std::time::Instant::now();
    let deadline = std::time::Instant::now() + timeout;
    loop {
        match pending.receive() {
            Ok(Some(reply)) => return Ok(*reply.payload()),
            Ok(None) => {}
            Err(e) => return Err(format!("cannot receive the reply: {e:?}")),
        }
        if pending.number_of_server_connections() == 0 && sent.elapsed() >= RESEND_UNSERVED {
            // No server had it: nothing was applied. The one in flight is
            // dropped before the next is sent (it holds a request slot).
            drop(pending);
            pending = send()?;
            sent = std::time::Instant::now();
        }
        if std::time::Instant::now() > deadline {
            return Err(if pending.number_of_server_connections() == 0 {
                "no daqd is serving commands on this prefix".to_owned()
            } else {
                format!("no reply within {:.1} s", timeout.as_secs_f64())
            });
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}
