//! The simulated robot: the servos on their bus, each driving a joint of the arm's rigid-body
//! dynamics (or, without a robot, a free shaft), stepped together at the physics rate, with the
//! scenario's timed faults and a record of the true joint state.

use crate::bus::VirtualBus;
use crate::dynamics::{ArmDynamics, DynamicsError};
use crate::faults::{FaultEvent, FaultKind, Rng, Scenario};
use firmware_shared::dynamixel::control_table::HardwareError;

/// Where a servo drives a joint: servo angle = `offset_rad` + `direction` · joint angle, the
/// robot's servo map (the same convention as the host's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mount {
    /// The servo's ID.
    pub servo_id: u8,
    /// The joint, as an index into the robot description's joints.
    pub joint: usize,
    /// The servo's angle (rad, 0 at its centre tick) with the joint at 0.
    pub offset_rad: f64,
    /// +1 or −1.
    pub direction: f64,
}

/// Why a simulation cannot be built or go on.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    /// A mount names a servo that is not on the bus.
    #[error("servo {0} of the servo map is not on the bus")]
    MissingServo(u8),
    /// A mount names a joint the robot does not have.
    #[error("servo {servo}: joint {joint} is not one of the robot's {dof} joints")]
    MissingJoint {
        /// The servo.
        servo: u8,
        /// The joint index.
        joint: usize,
        /// The robot's joint count.
        dof: usize,
    },
    /// Two servos on one joint, or one servo on two.
    #[error("servo {0} is mounted twice, or shares its joint with another")]
    DoubleMount(u8),
    /// A servo that drives nothing.
    #[error("servo {0} drives no joint of the robot")]
    UnmountedServo(u8),
    /// The dynamics failed (a non-finite state).
    #[error("physics")]
    Dynamics(#[from] DynamicsError),
}

/// A servo shaft with nothing on it but the rotor and a light horn.
#[derive(Clone, Copy, Debug)]
struct FreeShaft {
    angle_rad: f64,
    speed_rad_s: f64,
}

/// Rotor inertia through the gear plus a horn, kg·m², and the gearbox's damping, N·m·s/rad.
const FREE_SHAFT_INERTIA_KG_M2: f64 = 0.003;
const FREE_SHAFT_DAMPING: f64 = 0.02;
/// The physics step of servos without a robot, s.
const FREE_SHAFT_TIMESTEP_S: f64 = 0.001;

#[derive(Clone, Debug)]
enum Plant {
    Arm {
        dynamics: Box<ArmDynamics>,
        /// (servo index on the bus, mount).
        mounts: Vec<(usize, Mount)>,
        torques_nm: Vec<f64>,
    },
    Shafts(Vec<FreeShaft>),
}

/// The true joint state at every physics step, recorded from [`Simulation::start_recording`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Observation {
    /// The joints, in the description's order (servo IDs for free shafts).
    pub joint_names: Vec<String>,
    /// Simulated time of each sample, s.
    pub time_s: Vec<f64>,
    /// Joint angles, rad: one row of `joint_names.len()` per sample.
    pub positions_rad: Vec<f64>,
    /// Joint velocities, rad/s, as `positions_rad`.
    pub velocities_rad_s: Vec<f64>,
    /// The servos' torques on the joints, N·m, as `positions_rad`.
    pub torques_nm: Vec<f64>,
}

impl Observation {
    /// Samples recorded.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }
}

/// Servos and what they drive, stepped together.
#[derive(Clone, Debug)]
pub struct Simulation {
    bus: VirtualBus,
    plant: Plant,
    time_s: f64,
    /// Time asked for but not yet stepped (less than one step), s.
    pending_s: f64,
    events: Vec<FaultEvent>,
    next_event: usize,
    /// Simulated time of the first write to a servo, from which the events count, s.
    events_from_s: Option<f64>,
    port_closed: bool,
    recording: Option<Observation>,
    /// The largest |torque| on each joint so far, N·m (the description's joint order).
    peak_torques_nm: Vec<f64>,
}

impl Simulation {
    /// Servos on a bench, each turning a free shaft from where its Present Position says.
    pub fn servos_only(bus: VirtualBus) -> Self {
        let shafts = bus
            .servos()
            .iter()
            .map(|s| FreeShaft {
                angle_rad: s.shaft_rad(),
                speed_rad_s: 0.0,
            })
            .collect();
        Self::with_plant(bus, Plant::Shafts(shafts))
    }

    /// Servos driving the arm; every servo needs a mount and every mount a servo. The servos'
    /// Present registers start at the arm's present pose.
    pub fn with_arm(
        mut bus: VirtualBus,
        dynamics: ArmDynamics,
        mounts: &[Mount],
    ) -> Result<Self, SimError> {
        let dof = dynamics.model().dof();
        let mut placed = Vec::with_capacity(mounts.len());
        for mount in mounts {
            let index = bus
                .servos()
                .iter()
                .position(|s| s.id() == mount.servo_id)
                .ok_or(SimError::MissingServo(mount.servo_id))?;
            if mount.joint >= dof {
                return Err(SimError::MissingJoint {
                    servo: mount.servo_id,
                    joint: mount.joint,
                    dof,
                });
            }
            if placed
                .iter()
                .any(|(i, m): &(usize, Mount)| *i == index || m.joint == mount.joint)
            {
                return Err(SimError::DoubleMount(mount.servo_id));
            }
            placed.push((index, *mount));
        }
        if let Some(servo) = bus
            .servos()
            .iter()
            .enumerate()
            .find(|(i, _)| !placed.iter().any(|(p, _)| p == i))
        {
            return Err(SimError::UnmountedServo(servo.1.id()));
        }
        let q = dynamics.positions_rad();
        for (index, mount) in &placed {
            let shaft = mount.offset_rad + mount.direction * q[mount.joint];
            bus.servos_mut()[*index].place(shaft);
        }
        let torques_nm = vec![0.0; dof];
        Ok(Self::with_plant(
            bus,
            Plant::Arm {
                dynamics: Box::new(dynamics),
                mounts: placed,
                torques_nm,
            },
        ))
    }

    fn with_plant(bus: VirtualBus, plant: Plant) -> Self {
        let joints = match &plant {
            Plant::Arm { torques_nm, .. } => torques_nm.len(),
            Plant::Shafts(_) => 0,
        };
        Self {
            peak_torques_nm: vec![0.0; joints],
            bus,
            plant,
            time_s: 0.0,
            pending_s: 0.0,
            events: Vec::new(),
            next_event: 0,
            events_from_s: None,
            port_closed: false,
            recording: None,
        }
    }

    /// Injects a fault scenario: its wire faults now, its events at their times (counted from
    /// the first instruction that writes to a servo, the host's start of motion, so that a slow
    /// start-up cannot meet a fault meant for the run).
    pub fn set_scenario(&mut self, scenario: &Scenario) {
        self.bus.faults = scenario.wire.clone();
        self.bus.set_rng(Rng::new(scenario.seed));
        let mut events = scenario.events.clone();
        events.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        self.events = events;
        self.next_event = 0;
    }

    /// The bus.
    pub fn bus(&self) -> &VirtualBus {
        &self.bus
    }

    /// The bus, to look at or change servos and faults.
    pub fn bus_mut(&mut self) -> &mut VirtualBus {
        &mut self.bus
    }

    /// The arm's dynamics, when the servos drive a robot.
    pub fn arm(&self) -> Option<&ArmDynamics> {
        match &self.plant {
            Plant::Arm { dynamics, .. } => Some(dynamics),
            Plant::Shafts(_) => None,
        }
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The physics step, s.
    pub fn timestep_s(&self) -> f64 {
        match &self.plant {
            Plant::Arm { dynamics, .. } => dynamics.timestep_s(),
            Plant::Shafts(_) => FREE_SHAFT_TIMESTEP_S,
        }
    }

    /// The largest |torque| the servos have put on each joint so far, N·m, in the description's
    /// joint order (empty for servos on free shafts): how hard a run worked the motors.
    pub fn peak_torques_nm(&self) -> &[f64] {
        &self.peak_torques_nm
    }

    /// Whether a scenario has closed the port.
    pub fn port_closed(&self) -> bool {
        self.port_closed
    }

    /// Starts recording the true joint state at every step (discarding an earlier record).
    pub fn start_recording(&mut self) {
        let joint_names = match &self.plant {
            Plant::Arm { dynamics, .. } => {
                dynamics.model().joint_names().map(String::from).collect()
            }
            Plant::Shafts(_) => self
                .bus
                .servos()
                .iter()
                .map(|s| format!("servo {}", s.id()))
                .collect(),
        };
        self.recording = Some(Observation {
            joint_names,
            ..Observation::default()
        });
    }

    /// The record so far, which goes on recording.
    pub fn observation(&self) -> Option<&Observation> {
        self.recording.as_ref()
    }

    /// Stops recording and returns the record.
    pub fn take_observation(&mut self) -> Option<Observation> {
        self.recording.take()
    }

    /// Advances by `dt_s` seconds in whole physics steps (the remainder waits for the next
    /// call).
    pub fn advance(&mut self, dt_s: f64) -> Result<(), SimError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Ok(());
        }
        let h = self.timestep_s();
        self.pending_s += dt_s;
        while self.pending_s >= h {
            self.step()?;
            self.pending_s -= h;
        }
        Ok(())
    }

    /// One physics step.
    pub fn step(&mut self) -> Result<(), SimError> {
        self.fire_events();
        let h = self.timestep_s();
        let servos = self.bus.servos_mut();
        match &mut self.plant {
            Plant::Arm {
                dynamics,
                mounts,
                torques_nm,
            } => {
                torques_nm.iter_mut().for_each(|t| *t = 0.0);
                let (q, qd) = (dynamics.positions_rad(), dynamics.velocities_rad_s());
                for (index, m) in mounts.iter() {
                    let shaft = m.offset_rad + m.direction * q[m.joint];
                    let speed = m.direction * qd[m.joint];
                    let torque = servos[*index].actuate(shaft, speed, h);
                    torques_nm[m.joint] += m.direction * torque;
                }
                dynamics.step(torques_nm)?;
                for (peak, t) in self.peak_torques_nm.iter_mut().zip(torques_nm.iter()) {
                    *peak = peak.max(t.abs());
                }
            }
            Plant::Shafts(shafts) => {
                for (servo, shaft) in servos.iter_mut().zip(shafts.iter_mut()) {
                    let torque = servo.actuate(shaft.angle_rad, shaft.speed_rad_s, h);
                    // Semi-implicit Euler with the damping implicit, as the arm's.
                    let inertia = FREE_SHAFT_INERTIA_KG_M2;
                    shaft.speed_rad_s = (inertia * shaft.speed_rad_s + h * torque)
                        / (inertia + h * FREE_SHAFT_DAMPING);
                    shaft.angle_rad += h * shaft.speed_rad_s;
                }
            }
        }
        self.time_s += h;
        self.record();
        Ok(())
    }

    fn record(&mut self) {
        let Some(rec) = self.recording.as_mut() else {
            return;
        };
        rec.time_s.push(self.time_s);
        match &self.plant {
            Plant::Arm {
                dynamics,
                torques_nm,
                ..
            } => {
                rec.positions_rad
                    .extend_from_slice(dynamics.positions_rad());
                rec.velocities_rad_s
                    .extend_from_slice(dynamics.velocities_rad_s());
                rec.torques_nm.extend_from_slice(torques_nm);
            }
            Plant::Shafts(shafts) => {
                for (servo, s) in self.bus.servos().iter().zip(shafts) {
                    rec.positions_rad.push(s.angle_rad);
                    rec.velocities_rad_s.push(s.speed_rad_s);
                    rec.torques_nm.push(servo.physics().last().torque_nm);
                }
            }
        }
    }

    fn fire_events(&mut self) {
        if self.events_from_s.is_none() && self.bus.written() {
            self.events_from_s = Some(self.time_s);
        }
        // Until the first write, the scenario's clock has not started.
        let Some(from_s) = self.events_from_s else {
            return;
        };
        while let Some(event) = self.events.get(self.next_event) {
            if event.at_s > self.time_s - from_s {
                break;
            }
            let event = event.clone();
            self.next_event += 1;
            let servo = event.servo.and_then(|id| self.bus.servo_mut(id));
            match (event.fault, servo) {
                (FaultKind::Overheat, Some(s)) => {
                    let limit = f64::from(
                        s.table()[usize::from(
                            firmware_shared::dynamixel::control_table::address::TEMPERATURE_LIMIT,
                        )],
                    );
                    s.set_temperature_c(limit + 1.0);
                }
                (FaultKind::Overload, Some(s)) => s.inject_hardware_error(HardwareError(1 << 5)),
                (FaultKind::Vanish, _) => {
                    if let Some(id) = event.servo {
                        self.bus.faults.silent.push(id);
                    }
                }
                (FaultKind::Reappear, _) => {
                    self.bus.faults.silent.retain(|&id| Some(id) != event.servo);
                }
                (FaultKind::ClosePort, _) => self.port_closed = true,
                // A servo the bus does not have: nothing to do.
                (_, None) => {}
            }
        }
    }
}
