//! The daemon's inter-process interface on iceoryx2: the payloads and the
//! services they travel on.
//!
//! | service | pattern | payload | when |
//! |---|---|---|---|
//! | `<prefix>state` | publish-subscribe | [`TickState`] | every tick |
//! | `<prefix>health` | publish-subscribe | [`Health`] | once a second |
//! | `<prefix>events` | publish-subscribe | [`Event`] | on state changes, faults, commands |
//! | `<prefix>config` | publish-subscribe | [`ConfigText`] | at start (history 1) |
//! | `<prefix>command` | request-response | [`Command`] -> [`Reply`] | on request |
//! | `<root>/<prefix>stop.sock` | Unix stream socket | `disarm` -> one line | on request ([`stop`]) |
//!
//! Each publish-subscribe service admits one publisher (the daemon). In
//! timer and device pacing it never waits for a subscriber (a tick that
//! finds a full buffer is not delivered to it, and the sequence numbers say
//! what was lost); in lockstep it waits for the subscribers it waited for
//! ([`Delivery`], docs/ipc.md).

mod payload;
pub mod replay;
pub mod root;
mod services;
pub mod stop;
pub mod text;
mod trip;

pub use payload::*;
pub use services::{
    CommandClient, ConfigSubscriber, Delivery, HealthSubscriber, IpcConfig, IpcError, Services,
    StateSubscriber, command_client, command_server, node, open_config_subscriber,
    open_events_subscriber, open_health_subscriber, open_state_subscriber, receive_announced,
    request, service_name,
};
pub use trip::TripCauseInHealth;
