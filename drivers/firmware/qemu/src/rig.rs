//! The simulated rig inside the QEMU board, in place of the encoder, the
//! four load cells and the H-bridge: the paper's Eq. 12 plant (body 2 on
//! its direct-drive motor, Table 1's parameters as in the host's mock,
//! drivers/src/mock/plant.rs), integrated with RK4 at 1 ms under the
//! bridge's voltage held over each 1 ms period, and the ground reaction
//! (Eq. 6, 9) spread over the four cells. Simpler than the host's mock: a
//! smoothed Coulomb friction (no stiction), no disturbance, no end stop
//! beyond 90 degrees, a small deterministic noise on the cells.

use libm::{cos, sin};

/// Table 1 of the paper (NOTES.md), as the host mock's defaults.
const M1: f64 = 0.26;
const M2: f64 = 0.02066;
const IZZ: f64 = 3.326e-4;
const G: f64 = 9.81;
const L: f64 = 0.12;
const A: f64 = 0.005;
const B: f64 = 0.02;
const RA: f64 = 14.7;
const KA: f64 = 0.037;
const KB: f64 = 0.037;
const FC: f64 = 0.0024;
const FV: f64 = 1e-6;
/// The rate below which Coulomb friction fades in linearly, rad/s (its
/// slope, fc / this over the inertia, 76 /s, keeps the 1 ms RK4 step
/// stable).
const FC_SMOOTH: f64 = 0.05;
/// The bridge's supply, V: the full duty's voltage.
const SUPPLY_V: f64 = 24.0;
/// Where the body lies on the floor, rad from upright.
const END_STOP: f64 = core::f64::consts::FRAC_PI_2;
/// Encoder counts per radian (4000 counts a turn).
const COUNTS_PER_RAD: f64 = 4000.0 / (2.0 * core::f64::consts::PI);
/// The cells' x on the plate, m (at y = +-0.04 m: with the ZMP on the
/// rig's sagittal axis, y shares nothing), and their nominal gain, N/count.
const CELL_X: [f64; 4] = [0.04, -0.04, -0.04, 0.04];
const N_PER_COUNT: f64 = 2.0e-4;
/// Each cell's reading with the plate empty, counts.
const CELL_OFFSET: [f64; 4] = [38.0, -25.0, 17.0, -41.0];
/// The cells' noise, counts either side (uniform).
const NOISE: f64 = 60.0;
/// The lean each session starts from, rad (about 1.1 degrees): held there
/// until the bridge first drives, as an operator holds the body.
pub const START_LEAN: f64 = 0.02;
/// RK4 steps per 1 ms period: one is accurate for this plant (its
/// fastest time constant is 0.16 s) and keeps the soft-float work of a
/// period small.
const SUBSTEPS: u32 = 1;

/// What the bridge does to the armature over a period.
#[derive(Clone, Copy, PartialEq, Debug)]
pub enum Drive {
    /// Open: no current.
    Open,
    /// This fraction of the supply, -1..=1.
    Duty(f64),
}

/// The rig's state and its sensors' view of it.
pub struct Rig {
    q: f64,
    qd: f64,
    /// Held upright-ish by the operator until the bridge first drives.
    held: bool,
    noise: u32,
    drive: Drive,
}

impl Rig {
    /// The rig at rest, held at [`START_LEAN`].
    pub const fn new() -> Self {
        Self {
            q: START_LEAN,
            qd: 0.0,
            held: true,
            noise: 0x5eed_0001,
            drive: Drive::Open,
        }
    }

    /// Stands the body back at [`START_LEAN`], at rest, held until the
    /// bridge next drives (each session, as the host's emulator does).
    pub fn stand_up(&mut self) {
        self.q = START_LEAN;
        self.qd = 0.0;
        self.held = true;
    }

    /// Sets what the bridge applies from now on.
    pub fn set_drive(&mut self, drive: Drive) {
        if matches!(drive, Drive::Duty(_)) {
            self.held = false;
        }
        self.drive = drive;
    }

    /// The armature current, A (0 with the bridge open).
    pub fn current_a(&self) -> f64 {
        match self.drive {
            Drive::Open => 0.0,
            Drive::Duty(d) => (d.clamp(-1.0, 1.0) * SUPPLY_V - KB * self.qd) / RA,
        }
    }

    /// The encoder's count: the angle, 0 upright, positive q positive.
    pub fn encoder(&self) -> i32 {
        libm::round(self.q * COUNTS_PER_RAD) as i32
    }

    fn acceleration(&self, q: f64, qd: f64) -> f64 {
        let tau_m = match self.drive {
            Drive::Open => 0.0,
            Drive::Duty(d) => KA * (d.clamp(-1.0, 1.0) * SUPPLY_V - KB * qd) / RA,
        };
        let friction = FC * (qd / FC_SMOOTH).clamp(-1.0, 1.0) + FV * qd;
        (tau_m - friction + M2 * G * L * sin(q)) / (M2 * L * L + IZZ)
    }

    /// Integrates one 1 ms period under the drive set.
    pub fn advance_period(&mut self) {
        if self.held {
            return;
        }
        let h = 1e-3 / f64::from(SUBSTEPS);
        for _ in 0..SUBSTEPS {
            let (q, qd) = (self.q, self.qd);
            let k1 = (qd, self.acceleration(q, qd));
            let k2 = (
                qd + 0.5 * h * k1.1,
                self.acceleration(q + 0.5 * h * k1.0, qd + 0.5 * h * k1.1),
            );
            let k3 = (
                qd + 0.5 * h * k2.1,
                self.acceleration(q + 0.5 * h * k2.0, qd + 0.5 * h * k2.1),
            );
            let k4 = (
                qd + h * k3.1,
                self.acceleration(q + h * k3.0, qd + h * k3.1),
            );
            self.q = q + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            self.qd = qd + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            if self.q.abs() >= END_STOP {
                self.q = END_STOP.copysign(self.q);
                self.qd = 0.0;
            }
        }
    }

    /// The four cells' ADC readings: the ground reaction's vertical part
    /// (Eq. 6) at the ZMP (Eq. 9), spread over the corners by the
    /// least-norm share of a rigid plate, plus offset and noise, clipped
    /// to the 16-bit ADC's rails.
    pub fn cells(&mut self) -> [i32; 4] {
        let (q, qd) = (self.q, self.qd);
        let qdd = if self.held {
            0.0
        } else {
            self.acceleration(q, qd)
        };
        let (s, c) = (sin(q), cos(q));
        let r_h = M2 * L * s * qd * qd - M2 * L * c * qdd;
        let r_v = (M1 + M2) * G - M2 * L * s * qdd - M2 * L * c * qd * qd;
        // The joint's torque on the feet: what the motor and friction pass
        // on (Eq. 4 less the disturbance), the body's weight when held.
        let tau2 = (M2 * L * L + IZZ) * qdd - M2 * G * L * s;
        let zmp_x = (tau2 - r_h * (A + B)) / r_v;
        let d2 = CELL_X[0] * CELL_X[0];
        let mut out = [0; 4];
        for (i, o) in out.iter_mut().enumerate() {
            let force = r_v / 4.0 * (1.0 + CELL_X[i] * zmp_x / d2);
            let counts = CELL_OFFSET[i] + force / N_PER_COUNT + self.noise();
            *o = libm::round(counts).clamp(-32768.0, 32767.0) as i32;
        }
        out
    }

    /// Uniform noise in -NOISE..NOISE counts (xorshift32).
    fn noise(&mut self) -> f64 {
        let mut x = self.noise;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.noise = x;
        (f64::from(x) / f64::from(u32::MAX) * 2.0 - 1.0) * NOISE
    }
}
