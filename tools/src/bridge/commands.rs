//! Commands from Foxglove (`--allow-commands` only): the protocol's
//! services (arm, disarm, clear-fault, zero-encoder, controller,
//! compensation) and parameters (the joint and operational gains) sent to
//! the daemon's own command service, so that each goes through the
//! daemon's validation (`[control.bounds]` for the gains). Disarm goes
//! through the daemon's stop socket, which no other client can hold, and
//! is never queued behind another command.
//!
//! The SDK calls these handlers on its own threads, which must not block:
//! each request becomes a job for one command thread, which holds the
//! iceoryx2 client, and answers the responder when the daemon replies.

use std::collections::HashMap;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use daq::Config;
use daq_core::supervisor::{State, fault};
use daq_ipc::{self as ipc, Command, IpcConfig, Reply, command_kind};
use foxglove::Schema;
use foxglove::websocket::service::{Handler, Request, Responder, Service, ServiceSchema};
use foxglove::websocket::{
    AnyClient, GetParametersResponder, Parameter, ParameterHandler, ParameterValue,
    SetParametersResponder,
};
use serde_json::{Value, json};

/// How long a command waits for the daemon's reply (docs/ipc.md, C2).
const REPLY_WAIT: Duration = Duration::from_secs(2);

/// Calls other than disarm one client may have in flight in the bridge;
/// beyond them a call is answered at once with an error. The SDK refuses
/// ("Too many requests") a client's call when 32 of its calls hold its
/// permits: the bridge holds at most these, so a disarm always finds one.
pub const MAX_CALLS_IN_FLIGHT: usize = 8;

/// Encodings a disarm is accepted in (its body is never read); the
/// server lists them as its supported encodings, which the SDK checks a
/// call without a declared request encoding against.
pub const DISARM_ENCODINGS: [&str; 9] = [
    "json",
    "protobuf",
    "flatbuffer",
    "ros1",
    "cdr",
    "cbor",
    "msgpack",
    "text",
    "binary",
];

/// Sends one command and returns the daemon's reply.
type SendFn<'a> = dyn FnMut(Command) -> Result<Reply, String> + 'a;
/// Work for the command thread.
type Job = Box<dyn FnOnce(&mut SendFn<'_>) + Send>;

/// The gains as parameters: (name, mode, which of kp and kv).
const GAINS: [(&str, Mode, usize); 4] = [
    ("joint.kp", Mode::Joint, 0),
    ("joint.kv", Mode::Joint, 1),
    ("operational.kp", Mode::Operational, 0),
    ("operational.kv", Mode::Operational, 1),
];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Joint,
    Operational,
}

impl Mode {
    fn code(self) -> f64 {
        match self {
            Mode::Joint => 0.0,
            Mode::Operational => 1.0,
        }
    }
}

/// What the bridge knows of the gains: the announced configuration's,
/// then what was set through it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gains {
    joint: [f64; 2],
    operational: [f64; 2],
}

impl Gains {
    fn of(&mut self, mode: Mode) -> &mut [f64; 2] {
        match mode {
            Mode::Joint => &mut self.joint,
            Mode::Operational => &mut self.operational,
        }
    }
}

/// The way to the daemon's command service, shared by every handler.
pub struct Gate {
    jobs: Mutex<mpsc::Sender<Job>>,
    ipc: IpcConfig,
    gains: Mutex<Option<Gains>>,
    /// Calls other than disarm in flight, by client.
    in_flight: Mutex<HashMap<u32, usize>>,
}

impl Gate {
    /// Starts the command thread (its iceoryx2 client opens on the first
    /// command: the daemon serves commands only once its loop runs).
    pub fn start(ipc: &IpcConfig) -> Result<Arc<Self>, String> {
        let (tx, rx) = mpsc::channel::<Job>();
        let thread_ipc = ipc.clone();
        std::thread::Builder::new()
            .name("daq-foxglove-commands".into())
            .spawn(move || serve(&thread_ipc, &rx))
            .map_err(|e| format!("cannot start the command thread: {e}"))?;
        Ok(Arc::new(Self {
            jobs: Mutex::new(tx),
            ipc: ipc.clone(),
            gains: Mutex::new(None),
            in_flight: Mutex::new(HashMap::new()),
        }))
    }

    fn submit(&self, job: Job) {
        let jobs = self.jobs.lock().unwrap_or_else(|e| e.into_inner());
        // The thread runs as long as the process: a send cannot fail.
        let _ = jobs.send(job);
    }

    /// The daemon announced its configuration: its gains are the
    /// parameters' values from now.
    pub fn announce(&self, config: &Config) {
        let c = &config.control;
        *self.gains.lock().unwrap_or_else(|e| e.into_inner()) = Some(Gains {
            joint: [c.joint.kp, c.joint.kv],
            operational: [c.operational.kp, c.operational.kv],
        });
    }

    /// Takes one of `client`'s call slots, or says why not.
    fn take_slot(&self, client: u32) -> Result<(), String> {
        let mut in_flight = self.in_flight.lock().unwrap_or_else(|e| e.into_inner());
        let n = in_flight.entry(client).or_insert(0);
        if *n >= MAX_CALLS_IN_FLIGHT {
            return Err(format!(
                "busy: {n} calls of this client in flight; disarm is never refused"
            ));
        }
        *n += 1;
        Ok(())
    }

    /// Gives back one of `client`'s call slots.
    fn free_slot(&self, client: u32) {
        let mut in_flight = self.in_flight.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(n) = in_flight.get_mut(&client) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                in_flight.remove(&client);
            }
        }
    }

    fn gains(&self) -> Option<Gains> {
        *self.gains.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn set_gains(&self, mode: Mode, values: [f64; 2]) {
        if let Some(g) = self
            .gains
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_mut()
        {
            *g.of(mode) = values;
        }
    }
}

/// The command thread: one job at a time, one client for them all.
fn serve(ipc: &IpcConfig, jobs: &mpsc::Receiver<Job>) {
    let node = ipc::node(ipc, "daq_foxglove_commands");
    let mut client = None;
    while let Ok(job) = jobs.recv() {
        let mut send = |command: Command| -> Result<Reply, String> {
            let node = node.as_ref().map_err(|e| e.to_string())?;
            if client.is_none() {
                client = Some(ipc::command_client(node, ipc).map_err(|e| e.to_string())?);
            }
            let c = client.as_ref().ok_or("no command client")?;
            ipc::request(c, command, REPLY_WAIT)
        };
        job(&mut send);
    }
}

fn state_name(code: u32) -> &'static str {
    State::from_code(code).map_or("?", State::as_str)
}

/// A reply as the service's response, or the daemon's refusal as the
/// call's failure.
fn answer(reply: Result<Reply, String>) -> Result<Vec<u8>, String> {
    let r = reply?;
    if r.accepted == 1 {
        Ok(json!({
            "accepted": true,
            "state": state_name(r.state),
            "faults": fault::describe(r.faults),
            "reason": r.reason(),
        })
        .to_string()
        .into_bytes())
    } else {
        Err(format!(
            "refused by daqd: {} (state {}, faults: {})",
            r.reason(),
            state_name(r.state),
            fault::describe(r.faults)
        ))
    }
}

/// Reads the command a request asks for.
type Parse = fn(&Value) -> Result<Command, String>;

/// One service of the daemon's commands.
struct CommandService {
    gate: Arc<Gate>,
    /// The command a request asks for.
    parse: Parse,
    /// Whether this is disarm (its request is never read).
    disarm: bool,
}

/// A request's JSON: an empty payload is an empty object.
fn request_json(request: &Request) -> Result<Value, String> {
    let payload = request.payload();
    if payload.iter().all(u8::is_ascii_whitespace) {
        return Ok(json!({}));
    }
    serde_json::from_slice(payload)
        .map_err(|e| format!("{}: the request is not JSON: {e}", request.service_name()))
}

/// Disarms through the daemon's stop socket, on a thread of its own:
/// never behind another command, never refused for want of a slot.
fn disarm(ipc: IpcConfig, responder: Responder) {
    std::thread::spawn(move || {
        let answer = match ipc::stop::disarm(&ipc, REPLY_WAIT) {
            Ok(ipc::stop::StopAnswer::Accepted { state, faults }) => Ok(json!({
                "accepted": true,
                "state": state,
                "faults": fault::describe(faults),
                "reason": "disarmed: output off",
            })
            .to_string()
            .into_bytes()),
            Ok(ipc::stop::StopAnswer::Refused(reason)) => Err(format!("refused by daqd: {reason}")),
            Err(e) => Err(e),
        };
        responder.respond(answer);
    });
}

impl Handler for CommandService {
    fn call(&self, request: Request, responder: Responder) {
        // A disarm, whatever its body or encoding says.
        if self.disarm {
            return disarm(self.gate.ipc.clone(), responder);
        }
        let command = request_json(&request).and_then(|v| (self.parse)(&v));
        let command = match command {
            Ok(c) => c,
            Err(e) => return responder.respond(Err::<Vec<u8>, _>(e)),
        };
        let client = request.client_id().into();
        if let Err(e) = self.gate.take_slot(client) {
            // Answered now: the SDK's permit is free again.
            return responder.respond(Err::<Vec<u8>, _>(e));
        }
        let gate = Arc::clone(&self.gate);
        self.gate.submit(Box::new(move |send: &mut SendFn<'_>| {
            let reply = send(command);
            gate.free_slot(client);
            responder.respond(answer(reply));
        }));
    }
}

fn no_arguments(kind: u32, name: &'static str) -> impl Fn(&Value) -> Result<Command, String> {
    move |v| match v.as_object() {
        Some(m) if m.is_empty() => Ok(Command::new(kind, 0.0, 0.0, 0.0)),
        _ => Err(format!("{name} takes no arguments: send {{}}")),
    }
}

fn parse_arm(v: &Value) -> Result<Command, String> {
    no_arguments(command_kind::ARM, "arm")(v)
}
fn parse_disarm(v: &Value) -> Result<Command, String> {
    no_arguments(command_kind::DISARM, "disarm")(v)
}
fn parse_clear_fault(v: &Value) -> Result<Command, String> {
    no_arguments(command_kind::CLEAR_FAULT, "clear-fault")(v)
}
fn parse_zero_encoder(v: &Value) -> Result<Command, String> {
    no_arguments(command_kind::ZERO_ENCODER, "zero-encoder")(v)
}

fn parse_controller(v: &Value) -> Result<Command, String> {
    match v.get("mode").and_then(Value::as_str) {
        Some("joint") if v.as_object().is_some_and(|m| m.len() == 1) => Ok(Command::new(
            command_kind::SET_CONTROLLER,
            Mode::Joint.code(),
            0.0,
            0.0,
        )),
        Some("operational") if v.as_object().is_some_and(|m| m.len() == 1) => Ok(Command::new(
            command_kind::SET_CONTROLLER,
            Mode::Operational.code(),
            0.0,
            0.0,
        )),
        _ => Err(r#"controller: expected {"mode": "joint"} or {"mode": "operational"}"#.into()),
    }
}

fn parse_compensation(v: &Value) -> Result<Command, String> {
    match v.get("on").and_then(Value::as_bool) {
        Some(on) if v.as_object().is_some_and(|m| m.len() == 1) => Ok(Command::new(
            command_kind::SET_COMPENSATION,
            if on { 1.0 } else { 0.0 },
            0.0,
            0.0,
        )),
        _ => Err(r#"compensation: expected {"on": true} or {"on": false}"#.into()),
    }
}

fn schema_of(title: &str, properties: Value, required: &[&str]) -> Schema {
    let schema = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    });
    Schema::new(
        title,
        "jsonschema",
        serde_json::to_vec_pretty(&schema).unwrap_or_default(),
    )
}

/// The services, each a command of the daemon.
pub fn services(gate: &Arc<Gate>) -> Vec<Service> {
    let response = || {
        schema_of(
            "daq_foxglove::CommandReply",
            json!({
                "accepted": {"type": "boolean"},
                "state": {"type": "string", "description": "supervisor state after the command"},
                "faults": {"type": "string", "description": "latched faults after the command"},
                "reason": {"type": "string", "description": "what the daemon did"},
            }),
            &["accepted", "state", "faults", "reason"],
        )
    };
    let empty = |name: &str| schema_of(&format!("daq_foxglove::{name}"), json!({}), &[]);
    let table: [(&str, Schema, Parse); 6] = [
        ("arm", empty("Arm"), parse_arm),
        ("disarm", empty("Disarm"), parse_disarm),
        ("clear-fault", empty("ClearFault"), parse_clear_fault),
        ("zero-encoder", empty("ZeroEncoder"), parse_zero_encoder),
        (
            "controller",
            schema_of(
                "daq_foxglove::Controller",
                json!({"mode": {"type": "string", "enum": ["joint", "operational"]}}),
                &["mode"],
            ),
            parse_controller,
        ),
        (
            "compensation",
            schema_of(
                "daq_foxglove::Compensation",
                json!({"on": {"type": "boolean"}}),
                &["on"],
            ),
            parse_compensation,
        ),
    ];
    table
        .into_iter()
        .map(|(name, request, parse)| {
            let disarm = name == "disarm";
            let schema = ServiceSchema::new(format!("daq_foxglove::{name}"));
            // Disarm declares no request encoding: the SDK then takes any
            // of the server's (DISARM_ENCODINGS), and its body is not read.
            let schema = if disarm {
                schema
            } else {
                schema.with_request("json", request)
            };
            Service::builder(name, schema.with_response("json", response())).handler(
                CommandService {
                    gate: Arc::clone(gate),
                    parse,
                    disarm,
                },
            )
        })
        .collect()
}

/// The gains as Foxglove parameters.
pub struct GainParameters(pub Arc<Gate>);

fn values(gains: &Gains, names: &[String]) -> Vec<Parameter> {
    GAINS
        .iter()
        .filter(|(name, ..)| names.is_empty() || names.iter().any(|n| n == name))
        .map(|&(name, mode, i)| {
            let mut g = *gains;
            Parameter::float64(name, g.of(mode)[i])
        })
        .collect()
}

fn number(p: &Parameter) -> Option<f64> {
    match p.value {
        Some(ParameterValue::Float64(v)) => Some(v),
        Some(ParameterValue::Integer(v)) => Some(v as f64),
        _ => None,
    }
}

impl ParameterHandler for GainParameters {
    fn get(
        &self,
        client: AnyClient,
        names: Vec<String>,
        _request_id: Option<String>,
        responder: GetParametersResponder,
    ) {
        match self.0.gains() {
            Some(g) => responder.respond(values(&g, &names)),
            None => {
                client.send_warning("daqd has announced no configuration yet: no gains to show");
                responder.respond(Vec::new());
            }
        }
    }

    fn set(
        &self,
        client: AnyClient,
        parameters: Vec<Parameter>,
        _request_id: Option<String>,
        responder: SetParametersResponder,
    ) {
        let names: Vec<String> = parameters.iter().map(|p| p.name.clone()).collect();
        let Some(mut wanted) = self.0.gains() else {
            client.send_error("daqd has announced no configuration yet: its gains are unknown");
            return responder.respond(Vec::new());
        };
        let mut modes = Vec::new();
        for p in &parameters {
            let Some(&(_, mode, i)) = GAINS.iter().find(|(n, ..)| *n == p.name) else {
                client.send_error(format!(
                    "no parameter {} (joint.kp, joint.kv, operational.kp, operational.kv)",
                    p.name
                ));
                continue;
            };
            let Some(v) = number(p) else {
                client.send_error(format!("{}: expected a number", p.name));
                continue;
            };
            wanted.of(mode)[i] = v;
            if !modes.contains(&mode) {
                modes.push(mode);
            }
        }
        let gate = Arc::clone(&self.0);
        self.0.submit(Box::new(move |send: &mut SendFn<'_>| {
            for mode in modes {
                let [kp, kv] = *wanted.of(mode);
                match answer(send(Command::new(
                    command_kind::SET_GAINS,
                    mode.code(),
                    kp,
                    kv,
                ))) {
                    Ok(_) => gate.set_gains(mode, [kp, kv]),
                    Err(e) => client.send_error(e),
                }
            }
            let now = gate.gains().map_or_else(Vec::new, |g| values(&g, &names));
            responder.respond(now);
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_read_strictly_and_refused_with_the_form_expected() {
        assert_eq!(parse_arm(&json!({})).unwrap().kind, command_kind::ARM);
        assert!(
            parse_arm(&json!({"now": 1}))
                .unwrap_err()
                .contains("no arguments")
        );
        let c = parse_controller(&json!({"mode": "operational"})).unwrap();
        assert_eq!((c.kind, c.a), (command_kind::SET_CONTROLLER, 1.0));
        assert!(parse_controller(&json!({"mode": "fast"})).is_err());
        let c = parse_compensation(&json!({"on": false})).unwrap();
        assert_eq!((c.kind, c.a), (command_kind::SET_COMPENSATION, 0.0));
        assert!(parse_compensation(&json!({"on": "yes"})).is_err());
    }

    #[test]
    fn a_refusal_is_the_calls_failure_with_the_daemons_reason() {
        let mut r = Reply {
            accepted: 0,
            ..Reply::default()
        };
        r.reason = daq_ipc::to_fixed("|q| outside the arm window");
        let e = answer(Ok(r)).unwrap_err();
        assert!(e.starts_with("refused by daqd: |q| outside"), "{e}");
    }
}
