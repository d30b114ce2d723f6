//! A robot's servos managed safely: verified by ping, torque enabled without a jump, every
//! command through the safety limiter, hardware errors stopping motion, torque off at the end.

use firmware_shared::dynamixel::control_table::{HardwareError, Model, address};
use firmware_shared::dynamixel::units::{self, Ticks};
use firmware_shared::safety::{LimitReport, LimiterError, LimiterMode, SafetyLimiter};

use super::bus::{AnswerWait, BusError, ServoBus};
use super::config::ServoMap;

/// The most joints one chain drives.
pub const MAX_JOINTS: usize = 32;

/// Bytes of one Sync Read of a servo's state: Present Current (126) to Present Temperature (146).
const STATE_BYTES: u16 = address::PRESENT_TEMPERATURE + 1 - address::PRESENT_CURRENT;

/// Why the chain stopped or refused. Every error names the joint and its servo.
#[derive(Debug, thiserror::Error)]
pub enum ChainError {
    /// A transfer with one servo failed.
    #[error("joint {joint:?} (servo {id})")]
    Bus {
        /// The joint.
        joint: String,
        /// Its servo.
        id: u8,
        /// What failed.
        source: BusError,
    },
    /// A transfer with several servos failed before any one could be blamed.
    #[error("servo bus")]
    Chain(#[source] BusError),
    /// The servo answering for a joint is not the model the map says.
    #[error("joint {joint:?} (servo {id}): the map says {expected}, the servo is {found}")]
    WrongModel {
        /// The joint.
        joint: String,
        /// Its servo.
        id: u8,
        /// The map's model.
        expected: &'static str,
        /// What the servo reported.
        found: String,
    },
    /// A servo reports a hardware error; it has shut itself down, and the torque has been
    /// switched off everywhere (unless [`ServoChain::set_torque_off_on_fault`] left that to the
    /// caller).
    #[error(
        "joint {joint:?} (servo {id}) reports {faults}; its torque is off (`conductor servos reboot` clears it)"
    )]
    Hardware {
        /// The joint.
        joint: String,
        /// Its servo.
        id: u8,
        /// The faults, in words.
        faults: String,
    },
    /// A Return Delay Time the servos cannot take.
    #[error("a Return Delay Time of {0} µs: the servos take 0–508 µs")]
    ReturnDelay(u32),
    /// The limiter refused the call.
    #[error("safety limiter")]
    Limiter(#[from] LimiterError),
    /// Motion was asked with the torque off.
    #[error("torque is off: enable it first")]
    TorqueOff,
}

/// The state of one servo, in SI units.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ServoState {
    /// Joint angle, rad.
    pub position_rad: f32,
    /// Joint speed, rad/s.
    pub velocity_rad_s: f32,
    /// Motor current, mA (0 for models without current sensing).
    pub current_ma: f32,
    /// Supply, V.
    pub voltage_v: f32,
    /// Internal temperature, °C.
    pub temperature_c: f32,
    /// The hardware error bits.
    pub hardware_error: HardwareError,
}

/// A robot's servos behind one bus.
pub struct ServoChain<B: ServoBus> {
    bus: B,
    map: ServoMap,
    ids: Vec<u8>,
    limiter: SafetyLimiter<MAX_JOINTS>,
    torque_on: bool,
    torque_off_on_drop: bool,
    torque_off_on_fault: bool,
    records: Vec<u8>,
    read_buf: Vec<u8>,
    /// Each servo's last Sync Read answer: its alert bit, or `None` when it did not answer.
    answers: Vec<Option<bool>>,
    /// Each servo's Sync Reads in a row without its answer.
    silent_reads: Vec<u32>,
}

/// Attempts of a ping, a read or a write at start-up: a lost or garbled answer there should not
/// end a run that has not begun.
const START_ATTEMPTS: usize = 5;

/// Runs `transfer` until it succeeds, up to [`START_ATTEMPTS`] times while its answer is lost
/// or garbled; any other error is returned at once.
fn with_retries<T>(mut transfer: impl FnMut() -> Result<T, BusError>) -> Result<T, BusError> {
    let mut attempt = 1;
    loop {
        match transfer() {
            Err(BusError::Timeout { .. } | BusError::Corrupt { .. })
                if attempt < START_ATTEMPTS =>
            {
                attempt += 1;
            }
            result => return result,
        }
    }
}

/// The servos a Sync Read did not hear from this cycle (their angles are NaN).
#[derive(Debug)]
pub struct Unanswered {
    /// How many.
    pub count: usize,
    /// The one silent longest, and why.
    pub longest: ChainError,
    /// Its reads in a row without an answer, this one included.
    pub in_row: u32,
}

impl<B: ServoBus> ServoChain<B> {
    /// Pings every servo of `map` and checks its model. Touches nothing else.
    pub fn connect(mut bus: B, map: ServoMap) -> Result<Self, ChainError> {
        for (joint, model) in map.joints().iter().zip(&map.models) {
            let reply = with_retries(|| bus.ping(joint.id)).map_err(|source| ChainError::Bus {
                joint: joint.name.clone(),
                id: joint.id,
                source,
            })?;
            if reply.model_number != model.model_number {
                let found = Model::by_number(reply.model_number).map_or_else(
                    || format!("model number {}", reply.model_number),
                    |m| m.name.to_string(),
                );
                return Err(ChainError::WrongModel {
                    joint: joint.name.clone(),
                    id: joint.id,
                    expected: model.name,
                    found,
                });
            }
        }
        let limiter = SafetyLimiter::new(&map.limits, map.config.limiter.mode())?;
        let ids = map.ids();
        let n = ids.len();
        Ok(Self {
            bus,
            map,
            ids,
            limiter,
            torque_on: false,
            torque_off_on_drop: true,
            torque_off_on_fault: true,
            records: Vec::with_capacity(n * 5),
            read_buf: vec![0; n * usize::from(STATE_BYTES)],
            answers: vec![None; n],
            silent_reads: vec![0; n],
        })
    }

    /// The servo map.
    pub fn map(&self) -> &ServoMap {
        &self.map
    }

    /// The bus.
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.bus
    }

    /// Whether the torque is on.
    pub fn torque_on(&self) -> bool {
        self.torque_on
    }

    /// Leaves the torque as it is when the chain is dropped (for `conductor servos torque on`);
    /// by default a dropped chain switches it off.
    pub fn keep_torque_on_drop(&mut self) {
        self.torque_off_on_drop = false;
    }

    /// Whether a hardware fault switches the torque off everywhere at once (the default). A
    /// caller that clears this takes the fault over: the faulty servo has shut itself down,
    /// and the caller must bring the others to rest and switch them off (the conduct loop's
    /// soft stop).
    pub fn set_torque_off_on_fault(&mut self, on: bool) {
        self.torque_off_on_fault = on;
    }

    /// Changes how the limiter meets its bounds (say, [`LimiterMode::Delay`] for a
    /// point-to-point move or the soft stop), carrying on from the last command's pose and
    /// speed.
    pub fn set_limiter_mode(&mut self, mode: LimiterMode) {
        self.limiter.set_mode(mode);
    }

    /// How the limiter meets its bounds now.
    pub fn limiter_mode(&self) -> LimiterMode {
        self.limiter.mode()
    }

    fn joint_error(&self, index: usize, source: BusError) -> ChainError {
        let joint = &self.map.joints()[index];
        ChainError::Bus {
            joint: joint.name.clone(),
            id: joint.id,
            source,
        }
    }

    /// The servo a sync transfer's error names, by its index in the chain.
    fn chain_error_index(&self, source: &BusError) -> Option<usize> {
        let id = match source {
            BusError::Timeout { id }
            | BusError::Corrupt { id, .. }
            | BusError::Refused { id, .. } => Some(*id),
            _ => None,
        };
        id.and_then(|id| self.ids.iter().position(|&i| i == id))
    }

    /// Blames a sync transfer's error on the servo it names.
    fn chain_error(&self, source: BusError) -> ChainError {
        match self.chain_error_index(&source) {
            Some(index) => self.joint_error(index, source),
            None => ChainError::Chain(source),
        }
    }

    /// Writes each joint's range into its servo's Min/Max Position Limit (EEPROM), so that the
    /// servo itself refuses goals beyond it. Only with the torque off; only when asked.
    pub fn write_position_limits(&mut self) -> Result<(), ChainError> {
        self.disable_torque()?;
        for index in 0..self.ids.len() {
            let (low, high) = self.map.tick_range(index);
            let id = self.ids[index];
            self.bus
                .write(id, address::MIN_POSITION_LIMIT, &low.0.to_le_bytes())
                .and_then(|_| {
                    self.bus
                        .write(id, address::MAX_POSITION_LIMIT, &high.0.to_le_bytes())
                })
                .map_err(|e| self.joint_error(index, e))?;
        }
        Ok(())
    }

    /// Writes every servo's Return Delay Time (EEPROM, so the torque goes off first), the wait
    /// between an instruction and its answer: `delay_us` rounded down to the register's 2 µs,
    /// at most 508 µs. The factory's 500 µs is 5 ms of every control cycle with ten servos
    /// (their Sync Read answers one after another). Reads each back; returns them, µs.
    pub fn write_return_delay(&mut self, delay_us: u32) -> Result<Vec<u32>, ChainError> {
        let register = u8::try_from(delay_us / 2)
            .ok()
            .filter(|r| *r <= 254)
            .ok_or(ChainError::ReturnDelay(delay_us))?;
        self.disable_torque()?;
        let mut written = Vec::with_capacity(self.ids.len());
        for index in 0..self.ids.len() {
            let id = self.ids[index];
            let mut back = [0u8];
            let bus = &mut self.bus;
            with_retries(|| bus.write(id, address::RETURN_DELAY_TIME, &[register]))
                .and_then(|_| with_retries(|| bus.read(id, address::RETURN_DELAY_TIME, &mut back)))
                .map_err(|e| self.joint_error(index, e))?;
            written.push(2 * u32::from(back[0]));
        }
        Ok(written)
    }

    /// Switches the torque on without a jump: reads the present pose, makes it the goal,
    /// sets each servo's own profile velocity and acceleration from the map (by default the
    /// joint's limits: a second, independent bound), then enables the torque and starts the
    /// limiter from that pose.
    /// Returns the present joint angles, rad.
    pub fn enable_torque(&mut self) -> Result<Vec<f32>, ChainError> {
        // Servo by servo, each tried again on a lost answer: one Sync Read would need every
        // servo's answer at once, which a lossy wire rarely gives.
        let mut present = Vec::with_capacity(self.ids.len());
        for index in 0..self.ids.len() {
            let id = self.ids[index];
            let mut bytes = [0u8; 4];
            let bus = &mut self.bus;
            let alert = with_retries(|| bus.read(id, address::PRESENT_POSITION, &mut bytes))
                .map_err(|e| self.joint_error(index, e))?;
            self.answers[index] = Some(alert);
            present.push(
                self.map
                    .to_joint_rad(index, Ticks(i32::from_le_bytes(bytes))),
            );
        }
        // A servo already in fault is not switched on.
        self.check_alerts(|_, _| {})?;
        for (index, &angle) in present.iter().enumerate() {
            let id = self.ids[index];
            let (velocity_rad_s, acceleration_rad_s2) = self.map.profile(index);
            let goal = self.map.to_ticks(index, angle);
            let velocity = units::rad_s_to_velocity_units(velocity_rad_s).max(1) as u32;
            let acceleration = units::rad_s2_to_acceleration_units(acceleration_rad_s2);
            let bus = &mut self.bus;
            // Writes of values, so a write whose answer was lost is safely written again.
            with_retries(|| bus.write(id, address::GOAL_POSITION, &goal.0.to_le_bytes()))
                .and_then(|_| {
                    with_retries(|| {
                        bus.write(id, address::PROFILE_VELOCITY, &velocity.to_le_bytes())
                    })
                })
                .and_then(|_| {
                    with_retries(|| {
                        bus.write(
                            id,
                            address::PROFILE_ACCELERATION,
                            &acceleration.to_le_bytes(),
                        )
                    })
                })
                .map_err(|e| self.joint_error(index, e))?;
        }
        self.limiter.start(&present)?;
        self.sync_write_torque(true)?;
        self.torque_on = true;
        Ok(present)
    }

    /// Switches the torque off on every servo.
    pub fn disable_torque(&mut self) -> Result<(), ChainError> {
        self.torque_on = false;
        self.sync_write_torque(false)
    }

    fn sync_write_torque(&mut self, on: bool) -> Result<(), ChainError> {
        self.records.clear();
        for &id in &self.ids {
            self.records.extend_from_slice(&[id, u8::from(on)]);
        }
        self.bus
            .sync_write(address::TORQUE_ENABLE, 1, &self.records)
            .map_err(ChainError::Chain)
    }

    /// One control step: the targets (rad, joint order) through the limiter, then one Sync
    /// Write of goal positions. Writes what was commanded into `commands_rad`.
    pub fn command(
        &mut self,
        targets_rad: &[f32],
        dt_s: f32,
        commands_rad: &mut [f32],
    ) -> Result<LimitReport, ChainError> {
        if !self.torque_on {
            return Err(ChainError::TorqueOff);
        }
        let report = self.limiter.limit(targets_rad, dt_s, commands_rad)?;
        self.records.clear();
        for (index, (&id, &angle)) in self.ids.iter().zip(commands_rad.iter()).enumerate() {
            let ticks = self.map.to_ticks(index, angle);
            self.records.push(id);
            self.records.extend_from_slice(&ticks.0.to_le_bytes());
        }
        self.bus
            .sync_write(address::GOAL_POSITION, 4, &self.records)
            .map_err(ChainError::Chain)?;
        Ok(report)
    }

    /// A caller's buffer must hold one `what` per servo.
    fn check_slots(&self, given: usize, what: &str) -> Result<(), ChainError> {
        let n = self.ids.len();
        if given == n {
            Ok(())
        } else {
            Err(ChainError::Chain(BusError::Usage(format!(
                "{given} {what} slots for {n} servos"
            ))))
        }
    }

    /// One Sync Read of every servo's state. A servo with its alert bit set has its Hardware
    /// Error Status read; any fault switches the torque off everywhere and is returned.
    pub fn read_state(&mut self, out: &mut [ServoState]) -> Result<(), ChainError> {
        self.check_slots(out.len(), "state")?;
        let result = self.bus.sync_read(
            address::PRESENT_CURRENT,
            STATE_BYTES,
            &self.ids,
            &mut self.read_buf,
            &mut self.answers,
        );
        result.map_err(|e| self.chain_error(e))?;
        let stride = usize::from(STATE_BYTES);
        for (index, state) in out.iter_mut().enumerate() {
            let bytes = &self.read_buf[index * stride..(index + 1) * stride];
            let at = |register: u16| usize::from(register - address::PRESENT_CURRENT);
            let i16_at = |r| i16::from_le_bytes([bytes[at(r)], bytes[at(r) + 1]]);
            let i32_at = |r| {
                let a = at(r);
                i32::from_le_bytes([bytes[a], bytes[a + 1], bytes[a + 2], bytes[a + 3]])
            };
            let direction = f32::from(self.map.joints()[index].direction);
            *state = ServoState {
                position_rad: self
                    .map
                    .to_joint_rad(index, Ticks(i32_at(address::PRESENT_POSITION))),
                velocity_rad_s: direction
                    * units::velocity_units_to_rad_s(i32_at(address::PRESENT_VELOCITY)),
                current_ma: self.map.models[index].current_unit_ma.map_or(0.0, |unit| {
                    units::current_units_to_ma(i16_at(address::PRESENT_CURRENT), unit)
                }),
                voltage_v: units::voltage_units_to_v(i16_at(address::PRESENT_INPUT_VOLTAGE) as u16),
                temperature_c: f32::from(bytes[at(address::PRESENT_TEMPERATURE)]),
                hardware_error: HardwareError::default(),
            };
        }
        self.check_alerts(|index, error| out[index].hardware_error = error)
    }

    /// One Sync Read of every servo's present position, rad, into `out_rad`: the per-cycle
    /// read. The alert bit comes with every answer, so hardware errors stop motion at once. A
    /// servo that did not answer gets NaN, and is returned in [`Unanswered`]; when none
    /// answered, the read fails.
    pub fn read_positions(
        &mut self,
        out_rad: &mut [f32],
    ) -> Result<Option<Unanswered>, ChainError> {
        self.check_slots(out_rad.len(), "position")?;
        let n = self.ids.len();
        let result = self.bus.sync_read(
            address::PRESENT_POSITION,
            4,
            &self.ids,
            &mut self.read_buf[..4 * n],
            &mut self.answers,
        );
        for (silent, answer) in self.silent_reads.iter_mut().zip(&self.answers) {
            *silent = if answer.is_some() { 0 } else { *silent + 1 };
        }
        let unanswered = match result {
            Ok(()) => None,
            Err(e) if self.answers.iter().all(Option::is_none) => return Err(self.chain_error(e)),
            Err(e) => {
                let (index, &in_row) = self
                    .silent_reads
                    .iter()
                    .enumerate()
                    .max_by_key(|(_, n)| **n)
                    .unwrap_or((0, &0));
                // The bus named the first servo it missed; the longest silent one matters more.
                let longest = if self.chain_error_index(&e) == Some(index) {
                    self.chain_error(e)
                } else {
                    self.joint_error(
                        index,
                        BusError::Timeout {
                            id: self.ids[index],
                        },
                    )
                };
                Some(Unanswered {
                    count: self.answers.iter().filter(|a| a.is_none()).count(),
                    longest,
                    in_row,
                })
            }
        };
        for (index, (angle, bytes)) in out_rad
            .iter_mut()
            .zip(self.read_buf.chunks_exact(4))
            .enumerate()
        {
            *angle = if self.answers[index].is_some() {
                let ticks = Ticks(i32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]));
                self.map.to_joint_rad(index, ticks)
            } else {
                f32::NAN
            };
        }
        self.check_alerts(|_, _| {})?;
        Ok(unanswered)
    }

    /// Reads the Hardware Error Status of every servo whose last answer had its alert bit set,
    /// handing each to `record`; any fault switches the torque off everywhere and is returned.
    fn check_alerts(
        &mut self,
        mut record: impl FnMut(usize, HardwareError),
    ) -> Result<(), ChainError> {
        let mut fault = None;
        let mut next = 0;
        if self.answers.contains(&Some(true)) {
            // A fault is worth its time, whatever the cycle's read was given.
            self.bus.set_answer_wait(AnswerWait::Patient);
        }
        while let Some(offset) = self.answers[next..].iter().position(|&a| a == Some(true)) {
            let index = next + offset;
            next = index + 1;
            let mut error = [0u8];
            let (bus, id) = (&mut self.bus, self.ids[index]);
            with_retries(|| bus.read(id, address::HARDWARE_ERROR_STATUS, &mut error))
                .map_err(|e| self.joint_error(index, e))?;
            let error = HardwareError(error[0]);
            record(index, error);
            if error.any() && fault.is_none() {
                fault = Some((index, error));
            }
        }
        if let Some((index, error)) = fault {
            if self.torque_off_on_fault {
                // Stop everything first; report the fault even if that fails.
                let _ = self.disable_torque();
            }
            let joint = &self.map.joints()[index];
            return Err(ChainError::Hardware {
                joint: joint.name.clone(),
                id: joint.id,
                faults: error.faults().collect::<Vec<_>>().join(", "),
            });
        }
        Ok(())
    }

    /// Restarts joint `index`'s servo, clearing its hardware error; its torque comes back off.
    pub fn reboot(&mut self, index: usize) -> Result<(), ChainError> {
        self.torque_on = false;
        let id = self.ids[index];
        self.bus.reboot(id).map_err(|e| self.joint_error(index, e))
    }
}

impl<B: ServoBus> Drop for ServoChain<B> {
    fn drop(&mut self) {
        if self.torque_on && self.torque_off_on_drop {
            // Best effort: a chain dropped on an error path still lets go of the arm.
            let _ = self.disable_torque();
        }
    }
}

/// The chain's own behaviour on the simulator's servos in memory. The wire, the limiter and the
/// fault paths over a real pseudo-terminal are in `host/tests/servo_pty.rs`.
#[cfg(test)]
mod tests {
    use std::path::Path;

    use conductor_sim::{Faults, Rng, VirtualBus, VirtualServo};

    use super::*;
    use crate::servo::VirtualServoBus;

    const MAP: &str = r#"
[[joint]]
name = "right_shoulder_pitch"
id = 1
model = "XM430-W210"
min_deg = -30
max_deg = 30
max_velocity_deg_s = 120
max_acceleration_deg_s2 = 1500

[[joint]]
name = "right_elbow"
id = 2
model = "XM430-W210"
min_deg = 0
max_deg = 90
max_velocity_deg_s = 120
max_acceleration_deg_s2 = 1500

[[joint]]
name = "head_pan"
id = 3
model = "XM430-W210"
min_deg = -45
max_deg = 45
max_velocity_deg_s = 90
max_acceleration_deg_s2 = 1000
"#;

    fn three_servos(faults: Faults, seed: u64) -> Result<ServoChain<VirtualServoBus>, ChainError> {
        let model = Model::by_name("XM430-W210").expect("known");
        let mut servos = VirtualBus::new(
            [(1, 2048), (2, 2400), (3, 1900)]
                .into_iter()
                .map(|(id, ticks)| VirtualServo::new(model, id, Ticks(ticks)))
                .collect(),
        );
        servos.faults = faults;
        servos.set_rng(Rng::new(seed));
        let map = ServoMap::parse(MAP, Path::new("test.toml")).expect("valid map");
        ServoChain::connect(VirtualServoBus::new(servos), map)
    }

    #[test]
    fn a_silent_servo_is_nan_in_the_cycle_s_read_and_counted_in_a_row() {
        let mut chain = three_servos(Faults::default(), 1).expect("connects");
        chain.enable_torque().expect("torque on");
        let mut angles = [0.0f32; 3];
        assert!(chain.read_positions(&mut angles).expect("reads").is_none());
        assert!(angles.iter().all(|a| a.is_finite()));

        chain.bus_mut().servos().faults.silent = vec![2];
        for expected_in_row in 1..=3 {
            let missing = chain
                .read_positions(&mut angles)
                .expect("two of three answered")
                .expect("one did not");
            assert_eq!((missing.count, missing.in_row), (1, expected_in_row));
            assert!(
                matches!(missing.longest, ChainError::Bus { id: 2, .. }),
                "{}",
                missing.longest
            );
            assert!(angles[1].is_nan() && angles[0].is_finite() && angles[2].is_finite());
        }
        chain.bus_mut().servos().faults.silent.clear();
        assert!(chain.read_positions(&mut angles).expect("reads").is_none());
        chain.bus_mut().servos().faults.silent = vec![2];
        let missing = chain.read_positions(&mut angles).expect("reads");
        assert_eq!(
            missing.map(|m| m.in_row),
            Some(1),
            "an answer resets the count"
        );

        // No servo answering is not a reading at all.
        chain.bus_mut().servos().faults.silent = vec![1, 2, 3];
        assert!(matches!(
            chain.read_positions(&mut angles),
            Err(ChainError::Bus { id: 1, .. })
        ));
    }

    #[test]
    fn start_up_rides_out_lost_answers_and_names_a_servo_that_never_answers() {
        // A quarter of all answers lost: every ping, read and write of the start-up still
        // gets through in its five attempts (for this seed), and the torque comes on at the
        // present pose.
        let lossy = Faults {
            drop_rate: 0.25,
            ..Faults::default()
        };
        let mut chain = three_servos(lossy, 7).expect("connects through the losses");
        let present = chain.enable_torque().expect("torque on through the losses");
        let expected = [
            0.0f32,
            (2400.0 - 2048.0) * 360.0 / 4096.0,
            (1900.0 - 2048.0) * 360.0 / 4096.0,
        ];
        for (got, want) in present.iter().zip(expected) {
            assert!(
                (got.to_degrees() - want).abs() < 0.1,
                "{got} rad vs {want}°"
            );
        }
        let servos = chain.bus_mut().servos();
        assert!(servos.servos().iter().all(VirtualServo::torque_on));

        let gone = Faults {
            silent: vec![2],
            ..Faults::default()
        };
        let err = three_servos(gone, 1).err().expect("servo 2 never answers");
        assert!(
            matches!(
                &err,
                ChainError::Bus {
                    id: 2,
                    source: BusError::Timeout { .. },
                    ..
                }
            ),
            "{err}"
        );
        assert!(
            err.to_string().contains("\"right_elbow\" (servo 2)"),
            "{err}"
        );
    }
}
