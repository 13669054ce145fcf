//! The daemon's housekeeping thread while the loop runs: it serves the
//! command service (checking each command, handing it to the loop, and
//! answering it with the loop's outcome), reads calibration files off the
//! loop, announces what an applied command changed, says when the loop
//! stalls or the record fails, and prints the status lines. Nothing here
//! blocks: every command is answered within a calibration read's limit or a
//! few ticks.

use std::sync::Arc;
use std::sync::atomic::{AtomicI32, Ordering};

use daq_ipc::{self as ipc, Command, IPC_VERSION, Reply, to_fixed_marked};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::server::Server;

use super::announce::Announce;
use super::calibration_read::CalibrationRead;
use super::commands::{self, Checked, Outcome, check};
use super::notify::Notifier;
use super::relay::Publisher;
use super::task::Shared;
use super::{STALL_WARNING, status_line};
use crate::config::{Config, DriverConfig};

/// A command the loop has not answered yet.
pub(super) type PendingCommand =
    ActiveRequest<iceoryx2::service::ipc::Service, Command, (), Reply, ()>;

/// The command service's server.
type CommandServer = Server<iceoryx2::service::ipc::Service, Command, (), Reply, ()>;

/// What the housekeeping thread holds while the loop runs.
pub(super) struct Housekeeping<'a> {
    config: &'a Config,
    shared: &'a Arc<Shared>,
    publisher: &'a Publisher,
    server: CommandServer,
    notifier: Notifier,
    /// Commands handed to the loop, by token, with what they change in the
    /// announced configuration once applied.
    pending: Vec<(u64, PendingCommand, Option<Announce>)>,
    /// A calibration file being read, and the command that asked for it.
    reading: Option<(CalibrationRead, PendingCommand)>,
    /// The configuration as announced, with every applied change, so that
    /// its subscribers (daq-foxglove, a record started later) see what is
    /// in force.
    announced: Config,
    announced_hash: u64,
    token: u64,
    /// A loop that has not ticked for a second is said to be stalled, once
    /// per stall (the status lines stop with it).
    stall_reported: bool,
    recorder_failure: Option<Arc<AtomicI32>>,
    recorder_reported: bool,
    status_lines: bool,
}

impl<'a> Housekeeping<'a> {
    /// Serves the commands of `config`'s prefix for the loop of `shared`.
    pub(super) fn new(
        config: &'a Config,
        shared: &'a Arc<Shared>,
        publisher: &'a Publisher,
        calibration_hash: u64,
        recorder_failure: Option<Arc<AtomicI32>>,
        status_lines: bool,
    ) -> Result<Self, ipc::IpcError> {
        let node = ipc::node(&config.ipc, "daqd")?;
        let server = ipc::command_server(&node, &config.ipc)?;
        Ok(Self {
            config,
            shared,
            publisher,
            server,
            notifier: Notifier::from_env(),
            pending: Vec::new(),
            reading: None,
            announced: config.clone(),
            announced_hash: calibration_hash,
            token: 0,
            stall_reported: false,
            recorder_failure,
            recorder_reported: false,
            status_lines,
        })
    }

    /// One turn: systemd's watchdog, the stall, the commands, the
    /// calibration read, the loop's outcomes, the record, the status.
    pub(super) fn turn(&mut self, on_event: &mut impl FnMut(&str)) {
        self.notifier.poll(self.shared);
        self.watch_stall(on_event);
        self.serve_commands();
        self.finish_calibration_read(on_event);
        self.answer_outcomes();
        self.watch_recorder(on_event);
        self.print_status(on_event);
    }

    /// Says once when the loop has not ticked for [`STALL_WARNING`], and
    /// when it ticks again.
    fn watch_stall(&mut self, on_event: &mut impl FnMut(&str)) {
        let beat = self.shared.heartbeat_ns.load(Ordering::Relaxed);
        let silent_ns = rt_loop::monotonic_ns().saturating_sub(beat);
        if beat != 0 && silent_ns > STALL_WARNING.as_nanos() as u64 {
            if !self.stall_reported {
                self.stall_reported = true;
                on_event(&format!(
                    "daqd: WARNING: the loop has not ticked for {:.1} s (stalled in a read, a write or the scheduler); when it ticks again the supervisor judges the deadlines it missed",
                    silent_ns as f64 * 1e-9
                ));
            }
        } else if self.stall_reported && silent_ns < STALL_WARNING.as_nanos() as u64 {
            self.stall_reported = false;
            on_event("daqd: the loop ticks again");
        }
    }

    /// Takes every command waiting on the service: checked here, handed to
    /// the loop (a calibration file to read first), or refused.
    fn serve_commands(&mut self) {
        while let Ok(Some(request)) = self.server.receive() {
            let command = *request.payload();
            match check(&command, self.config) {
                Ok(Checked::Ready(req)) => {
                    let change = Announce::of(&req);
                    self.hand_to_loop(req, request, change);
                }
                Ok(Checked::ReadCalibration(path)) => self.start_calibration_read(path, request),
                Err(reason) => self.refuse(&request, &reason),
            }
        }
    }

    /// Queues `req` for the loop, to answer `request` when the loop has
    /// applied it; refused at once when the queue is full.
    fn hand_to_loop(
        &mut self,
        req: commands::Request,
        request: PendingCommand,
        change: Option<Announce>,
    ) {
        self.token += 1;
        if self.shared.commands.push((self.token, req)).is_ok() {
            self.pending.push((self.token, request, change));
        } else {
            self.refuse(&request, "the loop is busy: too many commands queued");
        }
    }

    /// Starts reading a calibration file off the loop (one at a time).
    fn start_calibration_read(&mut self, path: std::path::PathBuf, request: PendingCommand) {
        if self.reading.is_some() {
            self.refuse(
                &request,
                "another calibration file is being read: try again",
            );
            return;
        }
        match CalibrationRead::start(path) {
            Ok(read) => self.reading = Some((read, request)),
            Err(e) => self.refuse(&request, &e),
        }
    }

    /// A calibration read that has ended: its calibration to the loop, or
    /// its refusal (in full in the log: the reply holds 96 bytes of it).
    fn finish_calibration_read(&mut self, on_event: &mut impl FnMut(&str)) {
        let Some(result) = self.reading.as_ref().and_then(|(read, _)| read.poll()) else {
            return;
        };
        let Some((_, request)) = self.reading.take() else {
            return;
        };
        match result {
            Ok((cells, hash)) => self.hand_to_loop(
                commands::Request::SetCalibration(cells, hash),
                request,
                Some(Announce::Calibration(cells, hash)),
            ),
            Err(e) => {
                // The journal under systemd keeps the whole reason.
                on_event(&format!("daqd: load-calibration refused: {e}"));
                self.refuse(&request, &e);
            }
        }
    }

    /// Answers each command the loop has applied or refused, announcing
    /// what an accepted one changed.
    fn answer_outcomes(&mut self) {
        while let Some((done, outcome, state, faults)) = self.shared.outcomes.pop() {
            let Some(i) = self.pending.iter().position(|(t, _, _)| *t == done) else {
                continue;
            };
            let (_, request, change) = self.pending.swap_remove(i);
            if let (Outcome::Accepted(_), Some(change)) = (outcome, change) {
                change.apply(&mut self.announced, &mut self.announced_hash);
                self.publisher.announce(Box::new(ipc::ConfigText::new(
                    &self.announced.to_toml(),
                    self.announced_hash,
                )));
            }
            let reply = match outcome {
                Outcome::Accepted(what) => Reply {
                    version: IPC_VERSION,
                    accepted: 1,
                    state: state as u32,
                    faults,
                    reason: to_fixed_marked(what),
                },
                Outcome::Refused(why) => refusal(why, state as u32, faults),
            };
            let _ = request.send_copy(reply);
        }
    }

    /// Says once that the daemon's own record failed.
    fn watch_recorder(&mut self, on_event: &mut impl FnMut(&str)) {
        if self.recorder_reported {
            return;
        }
        let Some(code) = self
            .recorder_failure
            .as_ref()
            .map(|f| f.load(Ordering::Relaxed))
            .filter(|code| *code != 0)
        else {
            return;
        };
        self.recorder_reported = true;
        let why = if code > 0 {
            std::io::Error::from_raw_os_error(code).to_string()
        } else {
            "the record could not be written".to_owned()
        };
        on_event(&format!(
            "daqd: RECORDING FAILED: {why}; the loop goes on (its output never depends on the record), the record ends here"
        ));
    }

    /// The loop's once-a-second status: to systemd, and as a line.
    fn print_status(&mut self, on_event: &mut impl FnMut(&str)) {
        let simulated = matches!(self.config.driver, DriverConfig::Mock);
        while let Some(status) = self.shared.status.pop() {
            let line = status_line(&status, &self.config.supervisor, simulated);
            self.notifier.status(&line);
            if self.status_lines {
                on_event(&line);
            }
        }
    }

    /// The loop has ended: systemd is told, and every command still open
    /// is answered.
    pub(super) fn close(mut self) {
        self.notifier.stopping();
        for (_, request, _) in self.pending.drain(..) {
            let _ = request.send_copy(refusal("the daemon stopped", 0, 0));
        }
        if let Some((_, request)) = self.reading.take() {
            let _ = request.send_copy(refusal("the daemon stopped", 0, 0));
        }
    }

    fn refuse(&self, request: &PendingCommand, reason: &str) {
        let (state, faults) = self.shared.state_now();
        let _ = request.send_copy(refusal(reason, state, faults));
    }
}

/// A refusal, with the state and faults as they are.
fn refusal(reason: &str, state: u32, faults: u32) -> Reply {
    Reply {
        version: IPC_VERSION,
        accepted: 0,
        state,
        faults,
        reason: to_fixed_marked(reason),
    }
}
