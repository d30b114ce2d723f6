//! One virtual servo: a control table that answers Protocol 2.0 requests like the real one (its
//! access rules and value ranges), driving its shaft through [`ServoPhysics`].
//!
//! Position control only: Operating Mode 3 (position) and 4 (extended position) are modelled,
//! and writing another mode is answered with a Data Range error rather than simulated wrongly.
//! The profile is velocity-based (Drive Mode bit 2 clear).

use firmware_shared::dynamixel::control_table::{Access, Area, HardwareError, Model, address};
use firmware_shared::dynamixel::units::{
    self, CENTRE_TICKS, RAD_PER_TICK, REV_PER_MIN2_PER_ACCELERATION_UNIT, RPM_PER_VELOCITY_UNIT,
    TICKS_PER_TURN, Ticks,
};
use firmware_shared::dynamixel::{ErrorKind, StatusError};

use crate::motor::{AMBIENT_C, ControlInputs, MotorOutput, PWM_FULL, ServoPhysics};

/// Bytes of control table kept (the X series' table ends at 147).
pub const TABLE_BYTES: usize = 148;

/// Hardware Error Status bits the simulator raises.
const OVERHEATING_BIT: u8 = 1 << 2;
const OVERLOAD_BIT: u8 = 1 << 5;

/// A virtual servo of a known model.
#[derive(Clone, Debug)]
pub struct VirtualServo {
    model: &'static Model,
    table: [u8; TABLE_BYTES],
    physics: ServoPhysics,
    realtime_ms: f64,
}

/// Registers whose values are signed.
const SIGNED: [u16; 5] = [
    address::HOMING_OFFSET,
    address::GOAL_PWM,
    102, // Goal Current
    address::GOAL_VELOCITY,
    address::GOAL_POSITION,
];

impl VirtualServo {
    /// A servo at its factory settings with ID `id`, resting at `position`.
    pub fn new(model: &'static Model, id: u8, position: Ticks) -> Self {
        let mut servo = Self {
            model,
            table: [0; TABLE_BYTES],
            physics: ServoPhysics::new(model, f64::from(position.0)),
            realtime_ms: 0.0,
        };
        servo.put(address::MODEL_NUMBER, &model.model_number.to_le_bytes());
        servo.put(6, &[52]); // firmware version
        servo.put(address::ID, &[id]);
        servo.put(address::BAUD_RATE, &[1]);
        servo.put(address::RETURN_DELAY_TIME, &[250]);
        servo.put(address::OPERATING_MODE, &[3]);
        servo.put(13, &[2]); // protocol 2.0
        servo.put(address::MOVING_THRESHOLD, &10u32.to_le_bytes());
        servo.put(address::TEMPERATURE_LIMIT, &[80]);
        servo.put(address::MAX_VOLTAGE_LIMIT, &160u16.to_le_bytes());
        servo.put(address::MIN_VOLTAGE_LIMIT, &95u16.to_le_bytes());
        servo.put(address::PWM_LIMIT, &885u16.to_le_bytes());
        if model.current_unit_ma.is_some() {
            servo.put(address::CURRENT_LIMIT, &1193u16.to_le_bytes());
        }
        servo.put(
            address::VELOCITY_LIMIT,
            &model.max_velocity_limit.to_le_bytes(),
        );
        servo.put(address::MAX_POSITION_LIMIT, &4095u32.to_le_bytes());
        servo.put(address::MIN_POSITION_LIMIT, &0u32.to_le_bytes());
        servo.put(
            address::SHUTDOWN,
            &[OVERHEATING_BIT | (1 << 4) | OVERLOAD_BIT],
        );
        servo.put(address::STATUS_RETURN_LEVEL, &[2]);
        servo.put(address::VELOCITY_I_GAIN, &1920u16.to_le_bytes());
        servo.put(address::VELOCITY_P_GAIN, &100u16.to_le_bytes());
        servo.put(address::POSITION_P_GAIN, &800u16.to_le_bytes());
        servo.put(address::GOAL_POSITION, &position.0.to_le_bytes());
        servo.put(address::PRESENT_INPUT_VOLTAGE, &120u16.to_le_bytes());
        servo.put(address::PRESENT_POSITION, &position.0.to_le_bytes());
        servo.put(address::POSITION_TRAJECTORY, &position.0.to_le_bytes());
        servo.put(address::PRESENT_TEMPERATURE, &[AMBIENT_C as u8]);
        servo
    }

    /// The servo's ID.
    pub fn id(&self) -> u8 {
        self.table[usize::from(address::ID)]
    }

    /// The model.
    pub fn model(&self) -> &'static Model {
        self.model
    }

    /// The raw control table.
    pub fn table(&self) -> &[u8; TABLE_BYTES] {
        &self.table
    }

    /// The servo's internal physics (trajectory, temperature, last output).
    pub fn physics(&self) -> &ServoPhysics {
        &self.physics
    }

    /// Sets the winding temperature, °C (to start a scenario hot).
    pub fn set_temperature_c(&mut self, temperature_c: f64) {
        self.physics.set_temperature_c(temperature_c);
    }

    /// Return Delay Time, µs.
    pub fn return_delay_us(&self) -> u32 {
        2 * u32::from(self.table[usize::from(address::RETURN_DELAY_TIME)])
    }

    /// Status Return Level: 0 answers Ping only, 1 also reads, 2 every instruction.
    pub fn status_return_level(&self) -> u8 {
        self.table[usize::from(address::STATUS_RETURN_LEVEL)]
    }

    fn put(&mut self, address: u16, bytes: &[u8]) {
        let a = usize::from(address);
        self.table[a..a + bytes.len()].copy_from_slice(bytes);
    }

    fn get_u16(&self, address: u16) -> u16 {
        let a = usize::from(address);
        u16::from_le_bytes([self.table[a], self.table[a + 1]])
    }

    fn get_i32(&self, address: u16) -> i32 {
        let a = usize::from(address);
        i32::from_le_bytes([
            self.table[a],
            self.table[a + 1],
            self.table[a + 2],
            self.table[a + 3],
        ])
    }

    /// Whether the torque is on.
    pub fn torque_on(&self) -> bool {
        self.table[usize::from(address::TORQUE_ENABLE)] != 0
    }

    /// Sets Hardware Error Status; a fault in the Shutdown mask turns the torque off, as the
    /// real servo does, until a reboot.
    pub fn inject_hardware_error(&mut self, error: HardwareError) {
        self.table[usize::from(address::HARDWARE_ERROR_STATUS)] |= error.0;
        if error.0 & self.table[usize::from(address::SHUTDOWN)] != 0 {
            self.table[usize::from(address::TORQUE_ENABLE)] = 0;
        }
    }

    /// The status byte of the servo's answers.
    pub fn status_error(&self, error: Option<ErrorKind>) -> StatusError {
        StatusError {
            alert: self.table[usize::from(address::HARDWARE_ERROR_STATUS)] != 0,
            error,
        }
    }

    /// The shaft angle (rad, 0 at the centre tick, before Drive Mode and Homing Offset) as
    /// the servo reports it: Present Position, ticks.
    fn reported_ticks(&self, shaft_rad: f64) -> f64 {
        let raw = shaft_rad / f64::from(RAD_PER_TICK);
        let sign = self.direction();
        f64::from(CENTRE_TICKS) + sign * raw + f64::from(self.get_i32(address::HOMING_OFFSET))
    }

    /// The shaft angle (rad, 0 at the centre tick) that Present Position reports.
    pub fn shaft_rad(&self) -> f64 {
        let present = f64::from(self.get_i32(address::PRESENT_POSITION));
        let raw =
            present - f64::from(CENTRE_TICKS) - f64::from(self.get_i32(address::HOMING_OFFSET));
        self.direction() * raw * f64::from(RAD_PER_TICK)
    }

    /// Puts the shaft at `shaft_rad` (0 at the centre tick), at rest, as at power-on: the
    /// Present registers report it and Goal Position equals it.
    pub fn place(&mut self, shaft_rad: f64) {
        let present = self.reported_ticks(shaft_rad);
        self.physics.restart(present);
        self.put(
            address::GOAL_POSITION,
            &(present.round() as i32).to_le_bytes(),
        );
        let output = self.physics.last();
        self.observe(present, 0.0, output);
    }

    /// −1 when Drive Mode's reverse bit is set.
    fn direction(&self) -> f64 {
        if self.table[usize::from(address::DRIVE_MODE)] & 1 != 0 {
            -1.0
        } else {
            1.0
        }
    }

    /// One physics step of `dt_s` at the shaft's angle (rad, 0 at the centre) and speed
    /// (rad/s): runs the controller and the motor, raises overheating and overload, updates
    /// every Present register, and returns the torque on the shaft, N·m.
    pub fn actuate(&mut self, shaft_rad: f64, shaft_rad_s: f64, dt_s: f64) -> f64 {
        let sign = self.direction();
        let present = self.reported_ticks(shaft_rad);
        let present_ticks_s = sign * shaft_rad_s / f64::from(RAD_PER_TICK);
        let output = if self.torque_on() {
            let inputs = self.control_inputs();
            self.physics.drive(&inputs, present, present_ticks_s, dt_s)
        } else {
            self.physics.idle(present, dt_s)
        };
        let limit = f64::from(self.table[usize::from(address::TEMPERATURE_LIMIT)]);
        if self.physics.temperature_c() > limit {
            self.inject_hardware_error(HardwareError(OVERHEATING_BIT));
        }
        if self.physics.overloaded() {
            self.inject_hardware_error(HardwareError(OVERLOAD_BIT));
        }
        self.realtime_ms = (self.realtime_ms + dt_s * 1000.0) % 32_768.0;
        self.observe(present, present_ticks_s, output);
        sign * output.torque_nm
    }

    fn control_inputs(&self) -> ControlInputs {
        let ticks_per_rev = f64::from(TICKS_PER_TURN);
        let profile_velocity = self.get_i32(address::PROFILE_VELOCITY);
        let velocity_limit = self.get_i32(address::VELOCITY_LIMIT);
        let velocity_units = match (profile_velocity, velocity_limit) {
            (0, limit) => limit,
            (v, limit) => v.min(limit),
        };
        ControlInputs {
            goal_ticks: f64::from(self.get_i32(address::GOAL_POSITION)),
            profile_velocity_ticks_s: f64::from(velocity_units) * f64::from(RPM_PER_VELOCITY_UNIT)
                / 60.0
                * ticks_per_rev,
            profile_acceleration_ticks_s2: f64::from(self.get_i32(address::PROFILE_ACCELERATION))
                * f64::from(REV_PER_MIN2_PER_ACCELERATION_UNIT)
                / 3600.0
                * ticks_per_rev,
            pid: [
                f64::from(self.get_u16(address::POSITION_P_GAIN)),
                f64::from(self.get_u16(address::POSITION_I_GAIN)),
                f64::from(self.get_u16(address::POSITION_D_GAIN)),
            ],
            feedforward: [
                f64::from(self.get_u16(address::FEEDFORWARD_1ST_GAIN)),
                f64::from(self.get_u16(address::FEEDFORWARD_2ND_GAIN)),
            ],
            pwm_limit: f64::from(self.get_u16(address::PWM_LIMIT)),
            supply_v: f64::from(self.get_u16(address::PRESENT_INPUT_VOLTAGE))
                * f64::from(units::VOLTS_PER_UNIT),
        }
    }

    /// Writes the Present registers.
    fn observe(&mut self, present_ticks: f64, present_ticks_s: f64, output: MotorOutput) {
        let velocity_units = (present_ticks_s / f64::from(TICKS_PER_TURN) * 60.0
            / f64::from(RPM_PER_VELOCITY_UNIT))
        .round() as i32;
        let current_units = self
            .model
            .current_unit_ma
            .map_or(0.0, |unit| output.current_a * 1000.0 / f64::from(unit));
        let (trajectory, trajectory_speed) = self.physics.trajectory();
        let trajectory_units = (trajectory_speed / f64::from(TICKS_PER_TURN) * 60.0
            / f64::from(RPM_PER_VELOCITY_UNIT))
        .round() as i32;
        let threshold = self.get_i32(address::MOVING_THRESHOLD);
        let moving = velocity_units.abs() > threshold;
        let goal = f64::from(self.get_i32(address::GOAL_POSITION));
        let in_position = (goal - present_ticks).abs() <= 20.0;
        let profiling = self.torque_on() && trajectory != goal;
        self.put(
            address::PRESENT_POSITION,
            &(present_ticks.round() as i32).to_le_bytes(),
        );
        self.put(address::PRESENT_VELOCITY, &velocity_units.to_le_bytes());
        self.put(
            address::PRESENT_CURRENT,
            &(current_units.round().clamp(-32_768.0, 32_767.0) as i16).to_le_bytes(),
        );
        self.put(
            address::PRESENT_PWM,
            &(output.pwm.round().clamp(-PWM_FULL, PWM_FULL) as i16).to_le_bytes(),
        );
        self.put(
            address::POSITION_TRAJECTORY,
            &(trajectory.round() as i32).to_le_bytes(),
        );
        self.put(
            address::VELOCITY_TRAJECTORY,
            &trajectory_units.to_le_bytes(),
        );
        self.put(
            address::PRESENT_TEMPERATURE,
            &[self.physics.temperature_c().round().clamp(0.0, 255.0) as u8],
        );
        self.put(address::MOVING, &[u8::from(moving)]);
        // Bits 0 (in position), 1 (profile ongoing), 4–5 (trapezoidal profile).
        let status = u8::from(in_position) | u8::from(profiling) << 1 | 0b11 << 4;
        self.put(address::MOVING_STATUS, &[status]);
        self.put(
            address::REALTIME_TICK,
            &(self.realtime_ms as u16).to_le_bytes(),
        );
    }

    /// Reads `length` bytes at `address` into `out`.
    pub fn read(&self, address: u16, length: u16, out: &mut Vec<u8>) -> Result<(), ErrorKind> {
        let (a, n) = (usize::from(address), usize::from(length));
        let bytes = self.table.get(a..a + n).ok_or(ErrorKind::Access)?;
        out.extend_from_slice(bytes);
        Ok(())
    }

    /// The range the e-manual gives a register's values, or `None` where any value goes.
    fn value_range(&self, address: u16) -> Option<(i64, i64)> {
        let pwm_limit = i64::from(self.get_u16(address::PWM_LIMIT));
        let current_limit = i64::from(self.get_u16(address::CURRENT_LIMIT));
        let velocity_limit = i64::from(self.get_i32(address::VELOCITY_LIMIT));
        Some(match address {
            address::ID => (0, 252),
            address::BAUD_RATE => (0, 7),
            address::RETURN_DELAY_TIME => (0, 254),
            address::DRIVE_MODE => (0, 13),
            address::OPERATING_MODE => (3, 4),
            12 => (0, 253),
            13 => (1, 2),
            address::HOMING_OFFSET => (-1_044_479, 1_044_479),
            address::MOVING_THRESHOLD => (0, 1023),
            address::TEMPERATURE_LIMIT => (0, 100),
            address::MAX_VOLTAGE_LIMIT | address::MIN_VOLTAGE_LIMIT => (60, 160),
            address::PWM_LIMIT => (0, 885),
            address::CURRENT_LIMIT => (0, 2047),
            address::VELOCITY_LIMIT => (0, i64::from(self.model.max_velocity_limit)),
            address::MAX_POSITION_LIMIT | address::MIN_POSITION_LIMIT => (0, 4095),
            60 => (0, 3),
            address::TORQUE_ENABLE | address::LED => (0, 1),
            address::STATUS_RETURN_LEVEL => (0, 2),
            76..=84 | 88 | 90 => (0, 16_383),
            98 => (0, 127),
            address::GOAL_PWM => (-pwm_limit, pwm_limit),
            102 => (-current_limit, current_limit),
            address::GOAL_VELOCITY => (-velocity_limit, velocity_limit),
            address::PROFILE_ACCELERATION | address::PROFILE_VELOCITY => (0, 32_767),
            _ => return None,
        })
    }

    /// Writes `data` at `address`, with the real servo's checks: whole registers only, no
    /// read-only registers, EEPROM only with torque off, each value within its range (Data
    /// Range) and goal positions within the position limits (Data Limit). Nothing is written
    /// unless every register passes.
    pub fn write(&mut self, address: u16, data: &[u8]) -> Result<(), ErrorKind> {
        if usize::from(address) + data.len() > TABLE_BYTES {
            return Err(ErrorKind::Access);
        }
        let mut at = address;
        // In range: checked above against the 148-byte table.
        let end = address + data.len() as u16;
        while at < end {
            let register = self.model.register_at(at).ok_or(ErrorKind::Access)?;
            let size = u16::from(register.size);
            if at + size > end {
                return Err(ErrorKind::DataLength);
            }
            if register.access == Access::Read {
                return Err(ErrorKind::Access);
            }
            if register.area == Area::Eeprom && self.torque_on() {
                return Err(ErrorKind::Access);
            }
            let offset = usize::from(at - address);
            let value = register_value(
                &data[offset..offset + usize::from(size)],
                SIGNED.contains(&at),
            );
            if let Some((low, high)) = self.value_range(at)
                && !(low..=high).contains(&value)
            {
                return Err(ErrorKind::DataRange);
            }
            if at == address::GOAL_POSITION {
                let (low, high) = if self.table[usize::from(address::OPERATING_MODE)] == 4 {
                    (-1_048_575, 1_048_575)
                } else {
                    (
                        i64::from(self.get_i32(address::MIN_POSITION_LIMIT)),
                        i64::from(self.get_i32(address::MAX_POSITION_LIMIT)),
                    )
                };
                if !(low..=high).contains(&value) {
                    return Err(ErrorKind::DataLimit);
                }
            }
            at += size;
        }
        let torque_was_on = self.torque_on();
        self.put(address, data);
        if !torque_was_on && self.torque_on() {
            // The real servo refuses torque while a fault is latched.
            if self.table[usize::from(address::HARDWARE_ERROR_STATUS)] != 0 {
                self.table[usize::from(address::TORQUE_ENABLE)] = 0;
            } else {
                let present = f64::from(self.get_i32(address::PRESENT_POSITION));
                self.physics.restart(present);
            }
        }
        Ok(())
    }

    /// Clears the hardware error, as a reboot does (torque stays off).
    pub fn reboot(&mut self) {
        self.table[usize::from(address::HARDWARE_ERROR_STATUS)] = 0;
        self.table[usize::from(address::TORQUE_ENABLE)] = 0;
    }

    /// Factory Reset: `keep` 0xFF resets everything, 0x01 keeps the ID, 0x02 the ID and baud.
    pub fn factory_reset(&mut self, keep: u8) -> Result<(), ErrorKind> {
        if self.torque_on() {
            return Err(ErrorKind::Access);
        }
        let (id, baud) = (self.id(), self.table[usize::from(address::BAUD_RATE)]);
        let present = Ticks(self.get_i32(address::PRESENT_POSITION));
        let temperature = self.physics.temperature_c();
        *self = Self::new(self.model, if keep == 0xFF { 1 } else { id }, present);
        if keep == 0x02 {
            self.table[usize::from(address::BAUD_RATE)] = baud;
        }
        self.physics.set_temperature_c(temperature);
        Ok(())
    }
}

/// A little-endian register value.
fn register_value(bytes: &[u8], signed: bool) -> i64 {
    match (bytes.len(), signed) {
        (1, _) => i64::from(bytes[0]),
        (2, false) => i64::from(u16::from_le_bytes([bytes[0], bytes[1]])),
        (2, true) => i64::from(i16::from_le_bytes([bytes[0], bytes[1]])),
        (4, false) => i64::from(u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])),
        (4, true) => i64::from(i32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])),
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo() -> VirtualServo {
        VirtualServo::new(Model::by_name("XM430-W210").expect("known"), 3, Ticks(2048))
    }

    #[test]
    fn refuses_what_the_real_servo_refuses() {
        let mut s = servo();
        assert_eq!(
            s.write(address::PRESENT_POSITION, &[0; 4]),
            Err(ErrorKind::Access)
        );
        assert_eq!(
            s.write(address::GOAL_POSITION, &[0; 2]),
            Err(ErrorKind::DataLength)
        );
        s.write(address::MAX_POSITION_LIMIT, &3000u32.to_le_bytes())
            .expect("torque off");
        assert_eq!(
            s.write(address::GOAL_POSITION, &3500i32.to_le_bytes()),
            Err(ErrorKind::DataLimit)
        );
        assert_eq!(
            s.write(address::PROFILE_VELOCITY, &40_000u32.to_le_bytes()),
            Err(ErrorKind::DataRange)
        );
        assert_eq!(
            s.write(address::TORQUE_ENABLE, &[2]),
            Err(ErrorKind::DataRange)
        );
        assert_eq!(
            s.write(address::OPERATING_MODE, &[1]),
            Err(ErrorKind::DataRange)
        );
        s.write(address::TORQUE_ENABLE, &[1]).expect("writable");
        assert_eq!(
            s.write(address::MAX_POSITION_LIMIT, &4000u32.to_le_bytes()),
            Err(ErrorKind::Access)
        );
        s.inject_hardware_error(HardwareError(1 << 5));
        assert!(s.status_error(None).alert);
        assert!(!s.torque_on());
        // Torque stays off while the fault is latched; a reboot clears it.
        s.write(address::TORQUE_ENABLE, &[1]).expect("accepted");
        assert!(!s.torque_on());
        s.reboot();
        assert!(!s.status_error(None).alert);
        s.write(address::TORQUE_ENABLE, &[1]).expect("accepted");
        assert!(s.torque_on());
    }

    #[test]
    fn an_overheated_servo_shuts_down() {
        let mut s = servo();
        s.write(address::TORQUE_ENABLE, &[1]).expect("writable");
        s.set_temperature_c(85.0);
        s.actuate(0.0, 0.0, 0.001);
        assert!(!s.torque_on());
        assert_eq!(
            s.table()[usize::from(address::HARDWARE_ERROR_STATUS)],
            OVERHEATING_BIT
        );
    }

    #[test]
    fn present_registers_report_the_shaft() {
        let mut s = servo();
        s.write(address::DRIVE_MODE, &[1]).expect("torque off");
        // Reversed: a shaft at +0.1 rad reads 2048 − 65 ticks.
        s.actuate(0.1, 0.0, 0.001);
        let present = s.get_i32(address::PRESENT_POSITION);
        assert_eq!(present, 2048 - 65);
    }
}
