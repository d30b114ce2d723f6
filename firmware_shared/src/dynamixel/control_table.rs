//! Control tables of the supported servos (DYNAMIXEL X series, Protocol 2.0).
//!
//! All X-series models share one layout; the XL430 lacks the current registers (it reports a
//! load in 0.1 % instead). EEPROM registers can only be written with torque off.

/// Who may touch a register.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Read only.
    Read,
    /// Read and write.
    ReadWrite,
}

/// Where a register lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Area {
    /// Kept over power cycles; writable only with torque off.
    Eeprom,
    /// Lost at power off.
    Ram,
}

/// One register of a control table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Register {
    /// The e-manual's name.
    pub name: &'static str,
    /// First byte.
    pub address: u16,
    /// Bytes (1, 2 or 4), little-endian.
    pub size: u8,
    /// Access rights.
    pub access: Access,
    /// EEPROM or RAM.
    pub area: Area,
}

/// Addresses of the registers the runtime uses, the same on every supported model.
pub mod address {
    /// Model Number (2 bytes).
    pub const MODEL_NUMBER: u16 = 0;
    /// ID (1 byte).
    pub const ID: u16 = 7;
    /// Baud Rate index (1 byte).
    pub const BAUD_RATE: u16 = 8;
    /// Return Delay Time (1 byte, 2 µs).
    pub const RETURN_DELAY_TIME: u16 = 9;
    /// Drive Mode (1 byte): bit 0 reverses the direction.
    pub const DRIVE_MODE: u16 = 10;
    /// Operating Mode (1 byte): 3 is position control.
    pub const OPERATING_MODE: u16 = 11;
    /// Homing Offset (4 bytes, ticks).
    pub const HOMING_OFFSET: u16 = 20;
    /// Moving Threshold (4 bytes, 0.229 rpm).
    pub const MOVING_THRESHOLD: u16 = 24;
    /// Temperature Limit (1 byte, °C).
    pub const TEMPERATURE_LIMIT: u16 = 31;
    /// Max Voltage Limit (2 bytes, 0.1 V).
    pub const MAX_VOLTAGE_LIMIT: u16 = 32;
    /// Min Voltage Limit (2 bytes, 0.1 V).
    pub const MIN_VOLTAGE_LIMIT: u16 = 34;
    /// PWM Limit (2 bytes, 885 = 100 %).
    pub const PWM_LIMIT: u16 = 36;
    /// Current Limit (2 bytes, model's current unit).
    pub const CURRENT_LIMIT: u16 = 38;
    /// Velocity Limit (4 bytes, 0.229 rpm).
    pub const VELOCITY_LIMIT: u16 = 44;
    /// Max Position Limit (4 bytes, ticks).
    pub const MAX_POSITION_LIMIT: u16 = 48;
    /// Min Position Limit (4 bytes, ticks).
    pub const MIN_POSITION_LIMIT: u16 = 52;
    /// Shutdown (1 byte): which Hardware Error Status bits turn the torque off.
    pub const SHUTDOWN: u16 = 63;
    /// Torque Enable (1 byte).
    pub const TORQUE_ENABLE: u16 = 64;
    /// LED (1 byte).
    pub const LED: u16 = 65;
    /// Status Return Level (1 byte): 0 Ping only, 1 also Read, 2 everything.
    pub const STATUS_RETURN_LEVEL: u16 = 68;
    /// Hardware Error Status (1 byte), see [`HardwareError`](super::HardwareError).
    pub const HARDWARE_ERROR_STATUS: u16 = 70;
    /// Velocity I Gain (2 bytes).
    pub const VELOCITY_I_GAIN: u16 = 76;
    /// Velocity P Gain (2 bytes).
    pub const VELOCITY_P_GAIN: u16 = 78;
    /// Position D Gain (2 bytes; K_D = value / 16).
    pub const POSITION_D_GAIN: u16 = 80;
    /// Position I Gain (2 bytes; K_I = value / 65 536).
    pub const POSITION_I_GAIN: u16 = 82;
    /// Position P Gain (2 bytes; K_P = value / 128).
    pub const POSITION_P_GAIN: u16 = 84;
    /// Feedforward 2nd Gain (2 bytes; acceleration, value / 4).
    pub const FEEDFORWARD_2ND_GAIN: u16 = 88;
    /// Feedforward 1st Gain (2 bytes; velocity, value / 4).
    pub const FEEDFORWARD_1ST_GAIN: u16 = 90;
    /// Goal PWM (2 bytes, signed).
    pub const GOAL_PWM: u16 = 100;
    /// Goal Velocity (4 bytes, signed, 0.229 rpm).
    pub const GOAL_VELOCITY: u16 = 104;
    /// Profile Acceleration (4 bytes, 214.577 rev/min²).
    pub const PROFILE_ACCELERATION: u16 = 108;
    /// Profile Velocity (4 bytes, 0.229 rpm).
    pub const PROFILE_VELOCITY: u16 = 112;
    /// Goal Position (4 bytes, ticks).
    pub const GOAL_POSITION: u16 = 116;
    /// Realtime Tick (2 bytes, ms, wraps at 32 767).
    pub const REALTIME_TICK: u16 = 120;
    /// Moving (1 byte).
    pub const MOVING: u16 = 122;
    /// Moving Status (1 byte): bit 0 in position, bit 1 profile ongoing.
    pub const MOVING_STATUS: u16 = 123;
    /// Present PWM (2 bytes, signed).
    pub const PRESENT_PWM: u16 = 124;
    /// Present Current (2 bytes, signed, model's current unit; Present Load on the XL430).
    pub const PRESENT_CURRENT: u16 = 126;
    /// Present Velocity (4 bytes, signed, 0.229 rpm).
    pub const PRESENT_VELOCITY: u16 = 128;
    /// Present Position (4 bytes, signed, ticks).
    pub const PRESENT_POSITION: u16 = 132;
    /// Velocity Trajectory (4 bytes, signed, 0.229 rpm): the profile's present velocity.
    pub const VELOCITY_TRAJECTORY: u16 = 136;
    /// Position Trajectory (4 bytes, signed, ticks): the profile's present position.
    pub const POSITION_TRAJECTORY: u16 = 140;
    /// Present Input Voltage (2 bytes, 0.1 V).
    pub const PRESENT_INPUT_VOLTAGE: u16 = 144;
    /// Present Temperature (1 byte, °C).
    pub const PRESENT_TEMPERATURE: u16 = 146;
}

const fn reg(name: &'static str, address: u16, size: u8, access: Access, area: Area) -> Register {
    Register {
        name,
        address,
        size,
        access,
        area,
    }
}

use Access::{Read as R, ReadWrite as RW};
use Area::{Eeprom as E, Ram as M};

/// The X-series table with current control (XM430, XM540).
const XM_TABLE: &[Register] = &[
    reg("Model Number", 0, 2, R, E),
    reg("Model Information", 2, 4, R, E),
    reg("Firmware Version", 6, 1, R, E),
    reg("ID", 7, 1, RW, E),
    reg("Baud Rate", 8, 1, RW, E),
    reg("Return Delay Time", 9, 1, RW, E),
    reg("Drive Mode", 10, 1, RW, E),
    reg("Operating Mode", 11, 1, RW, E),
    reg("Secondary ID", 12, 1, RW, E),
    reg("Protocol Type", 13, 1, RW, E),
    reg("Homing Offset", 20, 4, RW, E),
    reg("Moving Threshold", 24, 4, RW, E),
    reg("Temperature Limit", 31, 1, RW, E),
    reg("Max Voltage Limit", 32, 2, RW, E),
    reg("Min Voltage Limit", 34, 2, RW, E),
    reg("PWM Limit", 36, 2, RW, E),
    reg("Current Limit", 38, 2, RW, E),
    reg("Velocity Limit", 44, 4, RW, E),
    reg("Max Position Limit", 48, 4, RW, E),
    reg("Min Position Limit", 52, 4, RW, E),
    reg("Startup Configuration", 60, 1, RW, E),
    reg("Shutdown", 63, 1, RW, E),
    reg("Torque Enable", 64, 1, RW, M),
    reg("LED", 65, 1, RW, M),
    reg("Status Return Level", 68, 1, RW, M),
    reg("Registered Instruction", 69, 1, R, M),
    reg("Hardware Error Status", 70, 1, R, M),
    reg("Velocity I Gain", 76, 2, RW, M),
    reg("Velocity P Gain", 78, 2, RW, M),
    reg("Position D Gain", 80, 2, RW, M),
    reg("Position I Gain", 82, 2, RW, M),
    reg("Position P Gain", 84, 2, RW, M),
    reg("Feedforward 2nd Gain", 88, 2, RW, M),
    reg("Feedforward 1st Gain", 90, 2, RW, M),
    reg("Bus Watchdog", 98, 1, RW, M),
    reg("Goal PWM", 100, 2, RW, M),
    reg("Goal Current", 102, 2, RW, M),
    reg("Goal Velocity", 104, 4, RW, M),
    reg("Profile Acceleration", 108, 4, RW, M),
    reg("Profile Velocity", 112, 4, RW, M),
    reg("Goal Position", 116, 4, RW, M),
    reg("Realtime Tick", 120, 2, R, M),
    reg("Moving", 122, 1, R, M),
    reg("Moving Status", 123, 1, R, M),
    reg("Present PWM", 124, 2, R, M),
    reg("Present Current", 126, 2, R, M),
    reg("Present Velocity", 128, 4, R, M),
    reg("Present Position", 132, 4, R, M),
    reg("Velocity Trajectory", 136, 4, R, M),
    reg("Position Trajectory", 140, 4, R, M),
    reg("Present Input Voltage", 144, 2, R, M),
    reg("Present Temperature", 146, 1, R, M),
    reg("Backup Ready", 147, 1, R, M),
];

/// Registers of the XM table that the XL430 lacks: Current Limit and Goal Current.
const NOT_ON_XL: [u16; 2] = [38, 102];

/// The XL430 table: the XM table without current limit or goal current, and Present Load in
/// place of Present Current at 126.
const XL_TABLE: &[Register] = &{
    let mut out = [XM_TABLE[0]; XM_TABLE.len() - NOT_ON_XL.len()];
    let (mut i, mut j) = (0, 0);
    while i < XM_TABLE.len() {
        let r = XM_TABLE[i];
        if r.address != NOT_ON_XL[0] && r.address != NOT_ON_XL[1] {
            out[j] = if r.address == address::PRESENT_CURRENT {
                reg("Present Load", r.address, r.size, r.access, r.area)
            } else {
                r
            };
            j += 1;
        }
        i += 1;
    }
    out
};

/// A servo model: its control table and the datasheet figures the limiter and simulator use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    /// The e-manual's name, e.g. `XM430-W210`.
    pub name: &'static str,
    /// What Ping and register 0 report.
    pub model_number: u16,
    /// The registers, in address order.
    pub registers: &'static [Register],
    /// mA per unit of Present/Goal Current; `None` where the model has no current sensing.
    pub current_unit_ma: Option<f32>,
    /// Stall torque at the nominal voltage, N·m.
    pub stall_torque_nm: f32,
    /// No-load speed at the nominal voltage, rpm.
    pub no_load_speed_rpm: f32,
    /// Nominal supply, V.
    pub nominal_voltage_v: f32,
    /// Stall current at the nominal voltage, A.
    pub stall_current_a: f32,
    /// Largest value of the Velocity Limit register, 0.229 rpm units.
    pub max_velocity_limit: u32,
}

/// The models this crate describes.
pub const MODELS: &[Model] = &[
    Model {
        name: "XM430-W210",
        model_number: 1030,
        registers: XM_TABLE,
        current_unit_ma: Some(2.69),
        stall_torque_nm: 3.0,
        no_load_speed_rpm: 77.0,
        nominal_voltage_v: 12.0,
        stall_current_a: 2.3,
        max_velocity_limit: 1023,
    },
    Model {
        name: "XM430-W350",
        model_number: 1020,
        registers: XM_TABLE,
        current_unit_ma: Some(2.69),
        stall_torque_nm: 4.1,
        no_load_speed_rpm: 46.0,
        nominal_voltage_v: 12.0,
        stall_current_a: 2.3,
        max_velocity_limit: 1023,
    },
    Model {
        name: "XM540-W270",
        model_number: 1120,
        registers: XM_TABLE,
        current_unit_ma: Some(2.69),
        stall_torque_nm: 10.6,
        no_load_speed_rpm: 30.0,
        nominal_voltage_v: 12.0,
        stall_current_a: 4.4,
        max_velocity_limit: 1023,
    },
    Model {
        name: "XL430-W250",
        model_number: 1060,
        registers: XL_TABLE,
        current_unit_ma: None,
        stall_torque_nm: 1.5,
        no_load_speed_rpm: 61.0,
        nominal_voltage_v: 12.0,
        stall_current_a: 1.4,
        max_velocity_limit: 1023,
    },
];

impl Model {
    /// The model a Ping reported.
    pub fn by_number(model_number: u16) -> Option<&'static Model> {
        MODELS.iter().find(|m| m.model_number == model_number)
    }

    /// The model of a name such as `XM430-W210` (case-insensitive).
    pub fn by_name(name: &str) -> Option<&'static Model> {
        MODELS.iter().find(|m| m.name.eq_ignore_ascii_case(name))
    }

    /// The register of an e-manual name.
    pub fn register(&self, name: &str) -> Option<&'static Register> {
        self.registers
            .iter()
            .find(|r| r.name.eq_ignore_ascii_case(name))
    }

    /// The register starting at `address`.
    pub fn register_at(&self, address: u16) -> Option<&'static Register> {
        self.registers.iter().find(|r| r.address == address)
    }

    /// No-load speed, rad/s.
    pub fn no_load_speed_rad_s(&self) -> f32 {
        self.no_load_speed_rpm * core::f32::consts::TAU / 60.0
    }
}

/// Hardware Error Status (register 70): the faults that make a servo shut its torque off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct HardwareError(pub u8);

impl HardwareError {
    /// The faults and their bits.
    pub const FAULTS: [(u8, &'static str); 5] = [
        (0, "input voltage out of range"),
        (2, "overheating"),
        (3, "motor encoder error"),
        (4, "electrical shock"),
        (5, "overload"),
    ];

    /// Whether any fault is set.
    pub fn any(self) -> bool {
        self.0 != 0
    }

    /// The descriptions of the faults that are set.
    pub fn faults(self) -> impl Iterator<Item = &'static str> {
        Self::FAULTS
            .into_iter()
            .filter(move |(bit, _)| self.0 & (1 << bit) != 0)
            .map(|(_, what)| what)
    }
}

/// Baud rates by the value of the Baud Rate register.
pub const BAUD_RATES: [(u8, u32); 8] = [
    (0, 9_600),
    (1, 57_600),
    (2, 115_200),
    (3, 1_000_000),
    (4, 2_000_000),
    (5, 3_000_000),
    (6, 4_000_000),
    (7, 4_500_000),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_ordered_and_do_not_overlap() {
        for model in MODELS {
            for pair in model.registers.windows(2) {
                assert!(
                    pair[0].address + u16::from(pair[0].size) <= pair[1].address,
                    "{}: {} overlaps {}",
                    model.name,
                    pair[0].name,
                    pair[1].name
                );
            }
            assert!(model.registers.iter().all(|r| matches!(r.size, 1 | 2 | 4)));
        }
    }

    #[test]
    fn addresses_match_the_tables() {
        let xm = Model::by_name("xm430-w210").expect("known");
        assert_eq!(xm.model_number, 1030);
        for (name, address, size, area) in [
            ("Goal Position", address::GOAL_POSITION, 4, Area::Ram),
            ("Present Position", address::PRESENT_POSITION, 4, Area::Ram),
            ("Present Current", address::PRESENT_CURRENT, 2, Area::Ram),
            (
                "Max Position Limit",
                address::MAX_POSITION_LIMIT,
                4,
                Area::Eeprom,
            ),
            (
                "Min Position Limit",
                address::MIN_POSITION_LIMIT,
                4,
                Area::Eeprom,
            ),
            ("Torque Enable", address::TORQUE_ENABLE, 1, Area::Ram),
            (
                "Hardware Error Status",
                address::HARDWARE_ERROR_STATUS,
                1,
                Area::Ram,
            ),
            (
                "Present Temperature",
                address::PRESENT_TEMPERATURE,
                1,
                Area::Ram,
            ),
        ] {
            let r = xm.register(name).expect(name);
            assert_eq!((r.address, r.size, r.area), (address, size, area), "{name}");
        }
        let xl = Model::by_number(1060).expect("known");
        assert!(xl.register("Goal Current").is_none());
        assert_eq!(xl.register_at(126).map(|r| r.name), Some("Present Load"));
        assert_eq!(
            xm.register("Present Position").map(|r| r.access),
            Some(Access::Read)
        );
    }

    #[test]
    fn hardware_error_bits() {
        let error = HardwareError(0b0010_0100);
        let faults: std::vec::Vec<_> = error.faults().collect();
        assert_eq!(faults, ["overheating", "overload"]);
        assert!(!HardwareError(0).any());
    }
}
