//! The physics inside one servo: the XM-series position controller (velocity-based trapezoid
//! profile, position PID with feedforward, PWM output), the DC motor behind its gearbox (a
//! linear torque–speed curve from stall torque and no-load speed), the winding's current and a
//! first-order thermal model, and the overheat and overload detectors.
//!
//! The controller follows the e-manual's block diagram for Position Control Mode: the profile
//! turns Goal Position into a desired trajectory; PWM = K_P·e + K_I·∫e + K_D·ė + K_FF1·v_d +
//! K_FF2·a_d with K_P = P/128, K_I = I/65 536, K_D = D/16, K_FF = FF/4, e in ticks, time in the
//! firmware's 1 ms control period; PWM is limited to PWM Limit (885 = 100 % of the supply).
//! The thermal constants are not in the datasheet: they are chosen so that a stalled servo
//! reaches its 80 °C limit in about a minute, as real ones do, and normal conducting warms it
//! by a few degrees.

use firmware_shared::dynamixel::control_table::Model;

/// PWM register value of a 100 % duty cycle.
pub const PWM_FULL: f64 = 885.0;
/// Thermal resistance winding → air, K/W (assumed).
const THERMAL_RESISTANCE_K_PER_W: f64 = 6.0;
/// Thermal time constant, s (assumed).
const THERMAL_TIME_CONSTANT_S: f64 = 100.0;
/// Ambient temperature, °C.
pub const AMBIENT_C: f64 = 25.0;
/// Current above this fraction of the stall current, held for [`OVERLOAD_TIME_S`], is an
/// overload.
const OVERLOAD_FRACTION: f64 = 0.9;
/// See [`OVERLOAD_FRACTION`], s.
const OVERLOAD_TIME_S: f64 = 1.0;
/// The firmware's control period, s: the time base of the I and D gains.
const CONTROL_PERIOD_S: f64 = 0.001;

/// What the controller reads from the control table each step (servo units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlInputs {
    /// Goal Position, ticks.
    pub goal_ticks: f64,
    /// Profile Velocity, ticks/s (0: unlimited).
    pub profile_velocity_ticks_s: f64,
    /// Profile Acceleration, ticks/s² (0: unlimited).
    pub profile_acceleration_ticks_s2: f64,
    /// Position P, I, D gains as register values.
    pub pid: [f64; 3],
    /// Feedforward 1st and 2nd gains as register values.
    pub feedforward: [f64; 2],
    /// PWM Limit, register value.
    pub pwm_limit: f64,
    /// Supply voltage, V.
    pub supply_v: f64,
}

/// One step's outputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorOutput {
    /// Torque on the output shaft, N·m.
    pub torque_nm: f64,
    /// PWM, register units (±885).
    pub pwm: f64,
    /// Winding current, A.
    pub current_a: f64,
}

/// The servo's internal state.
#[derive(Clone, Debug, PartialEq)]
pub struct ServoPhysics {
    model: &'static Model,
    /// Desired trajectory: position (ticks) and velocity (ticks/s).
    trajectory_ticks: f64,
    trajectory_ticks_s: f64,
    trajectory_ticks_s2: f64,
    integral_tick_ms: f64,
    previous_error_ticks: Option<f64>,
    temperature_c: f64,
    overload_s: f64,
    last: MotorOutput,
}

impl ServoPhysics {
    /// A cold, idle servo of `model` at `position_ticks`.
    pub fn new(model: &'static Model, position_ticks: f64) -> Self {
        Self {
            model,
            trajectory_ticks: position_ticks,
            trajectory_ticks_s: 0.0,
            trajectory_ticks_s2: 0.0,
            integral_tick_ms: 0.0,
            previous_error_ticks: None,
            temperature_c: AMBIENT_C,
            overload_s: 0.0,
            last: MotorOutput {
                torque_nm: 0.0,
                pwm: 0.0,
                current_a: 0.0,
            },
        }
    }

    /// Winding temperature, °C.
    pub fn temperature_c(&self) -> f64 {
        self.temperature_c
    }

    /// Sets the winding temperature (°C), e.g. to start a run hot.
    pub fn set_temperature_c(&mut self, temperature_c: f64) {
        if temperature_c.is_finite() {
            self.temperature_c = temperature_c;
        }
    }

    /// The profile's present position (ticks) and velocity (ticks/s).
    pub fn trajectory(&self) -> (f64, f64) {
        (self.trajectory_ticks, self.trajectory_ticks_s)
    }

    /// The last step's output.
    pub fn last(&self) -> MotorOutput {
        self.last
    }

    /// How long the current has been at overload level, s.
    pub fn overload_s(&self) -> f64 {
        self.overload_s
    }

    /// Restarts the profile from the shaft's present position (torque on, reboot).
    pub fn restart(&mut self, position_ticks: f64) {
        self.trajectory_ticks = position_ticks;
        self.trajectory_ticks_s = 0.0;
        self.trajectory_ticks_s2 = 0.0;
        self.integral_tick_ms = 0.0;
        self.previous_error_ticks = None;
        self.overload_s = 0.0;
    }

    /// One step of `dt_s` with torque on: advances the profile, runs the PID and the motor at
    /// the shaft's position (ticks) and speed (ticks/s), and heats the winding.
    pub fn drive(
        &mut self,
        inputs: &ControlInputs,
        shaft_ticks: f64,
        shaft_ticks_s: f64,
        dt_s: f64,
    ) -> MotorOutput {
        self.advance_profile(inputs, dt_s);
        let error = self.trajectory_ticks - shaft_ticks;
        self.integral_tick_ms += error * dt_s / CONTROL_PERIOD_S;
        let derivative = self
            .previous_error_ticks
            .map_or(0.0, |p| (error - p) * CONTROL_PERIOD_S / dt_s);
        self.previous_error_ticks = Some(error);
        let [p, i, d] = inputs.pid;
        let [ff1, ff2] = inputs.feedforward;
        let per_ms = CONTROL_PERIOD_S;
        let pwm = p / 128.0 * error
            + i / 65_536.0 * self.integral_tick_ms
            + d / 16.0 * derivative
            + ff1 / 4.0 * self.trajectory_ticks_s * per_ms
            + ff2 / 4.0 * self.trajectory_ticks_s2 * per_ms * per_ms;
        let limit = inputs.pwm_limit.clamp(0.0, PWM_FULL);
        let pwm = pwm.clamp(-limit, limit);
        self.output(pwm, inputs.supply_v, shaft_ticks_s, dt_s)
    }

    /// One step of `dt_s` with torque off: no torque, the winding cools, the profile follows
    /// the shaft.
    pub fn idle(&mut self, shaft_ticks: f64, dt_s: f64) -> MotorOutput {
        self.restart(shaft_ticks);
        self.output(0.0, 0.0, 0.0, dt_s)
    }

    /// The motor at duty `pwm`: τ = τ_stall·(V/V_nom·pwm/885 − ω/ω_no-load).
    fn output(&mut self, pwm: f64, supply_v: f64, shaft_ticks_s: f64, dt_s: f64) -> MotorOutput {
        let stall_nm = f64::from(self.model.stall_torque_nm);
        let stall_a = f64::from(self.model.stall_current_a);
        let nominal_v = f64::from(self.model.nominal_voltage_v);
        let no_load_rad_s = f64::from(self.model.no_load_speed_rpm) * std::f64::consts::TAU / 60.0;
        let speed_rad_s = shaft_ticks_s * std::f64::consts::TAU / 4096.0;
        let drive = if pwm == 0.0 {
            // H-bridge off: no back-EMF current flows, the shaft coasts.
            0.0
        } else {
            supply_v / nominal_v * pwm / PWM_FULL - speed_rad_s / no_load_rad_s
        };
        let current_a = stall_a * drive;
        let torque_nm = stall_nm * drive;
        // Winding heat: I²R with R = V_nom / I_stall.
        let heat_w = current_a * current_a * nominal_v / stall_a;
        let rise = heat_w * THERMAL_RESISTANCE_K_PER_W;
        self.temperature_c +=
            (AMBIENT_C + rise - self.temperature_c) * (dt_s / THERMAL_TIME_CONSTANT_S).min(1.0);
        if current_a.abs() >= OVERLOAD_FRACTION * stall_a {
            self.overload_s += dt_s;
        } else {
            self.overload_s = 0.0;
        }
        self.last = MotorOutput {
            torque_nm,
            pwm,
            current_a,
        };
        self.last
    }

    /// Whether the overload detector has tripped.
    pub fn overloaded(&self) -> bool {
        self.overload_s >= OVERLOAD_TIME_S
    }

    /// The velocity-based profile: a trapezoid (or a rectangle when acceleration is 0, a step
    /// when velocity is 0) from the present trajectory toward the goal, replanned every step
    /// so that a new goal mid-motion blends as the firmware's does.
    fn advance_profile(&mut self, inputs: &ControlInputs, dt_s: f64) {
        let goal = inputs.goal_ticks;
        let v_max = inputs.profile_velocity_ticks_s;
        let a_max = inputs.profile_acceleration_ticks_s2;
        let (p, v) = (self.trajectory_ticks, self.trajectory_ticks_s);
        let remaining = goal - p;
        if v_max <= 0.0 {
            self.trajectory_ticks = goal;
            self.trajectory_ticks_s = 0.0;
            self.trajectory_ticks_s2 = 0.0;
            return;
        }
        let direction = remaining.signum();
        let next_v = if a_max <= 0.0 {
            direction * v_max
        } else if v * direction < 0.0 || remaining.abs() <= v * v / (2.0 * a_max) {
            // Moving away, or within the stopping distance: brake toward zero.
            v - v.signum() * (a_max * dt_s).min(v.abs())
        } else {
            (v + direction * a_max * dt_s).clamp(-v_max, v_max)
        };
        let step = next_v * dt_s;
        if remaining == 0.0 || (step * direction > 0.0 && step.abs() >= remaining.abs()) {
            // This step reaches the goal: arrive at rest.
            self.trajectory_ticks = goal;
            self.trajectory_ticks_s2 = -v / dt_s;
            self.trajectory_ticks_s = 0.0;
            return;
        }
        self.trajectory_ticks = p + step;
        self.trajectory_ticks_s2 = (next_v - v) / dt_s;
        self.trajectory_ticks_s = next_v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn xm430() -> &'static Model {
        Model::by_name("XM430-W210").expect("known")
    }

    fn inputs(goal: f64) -> ControlInputs {
        ControlInputs {
            goal_ticks: goal,
            profile_velocity_ticks_s: 1000.0,
            profile_acceleration_ticks_s2: 5000.0,
            pid: [800.0, 0.0, 0.0],
            feedforward: [0.0, 0.0],
            pwm_limit: PWM_FULL,
            supply_v: 12.0,
        }
    }

    #[test]
    fn the_profile_is_a_trapezoid_that_ends_on_the_goal() {
        let mut s = ServoPhysics::new(xm430(), 0.0);
        let dt = 0.001;
        let mut peak: f64 = 0.0;
        let mut t_arrive = None;
        for k in 0..3000 {
            s.advance_profile(&inputs(2000.0), dt);
            let (p, v) = s.trajectory();
            peak = peak.max(v);
            assert!(p <= 2000.0 + 1e-9, "overshoot at step {k}: {p}");
            if t_arrive.is_none() && p == 2000.0 {
                t_arrive = Some(k as f64 * dt);
            }
        }
        // Accelerate 0.2 s to 1000 ticks/s (100 ticks), cruise 1.8 s, brake 0.2 s: 2.2 s.
        assert!((peak - 1000.0).abs() < 1e-6, "{peak}");
        let t = t_arrive.expect("arrives");
        assert!((t - 2.2).abs() < 0.01, "arrived after {t} s");
        assert_eq!(s.trajectory(), (2000.0, 0.0));
    }

    #[test]
    fn the_motor_follows_its_torque_speed_curve() {
        let mut s = ServoPhysics::new(xm430(), 0.0);
        // Full duty at stall: the datasheet's stall torque and current.
        let out = s.output(PWM_FULL, 12.0, 0.0, 0.001);
        assert!((out.torque_nm - 3.0).abs() < 1e-12);
        assert!((out.current_a - 2.3).abs() < 1e-6);
        // Full duty at the no-load speed: no torque.
        let no_load_ticks_s = 77.0 / 60.0 * 4096.0;
        let out = s.output(PWM_FULL, 12.0, no_load_ticks_s, 0.001);
        assert!(out.torque_nm.abs() < 1e-9);
        // Half speed, full duty: half the stall torque.
        let out = s.output(PWM_FULL, 12.0, no_load_ticks_s / 2.0, 0.001);
        assert!((out.torque_nm - 1.5).abs() < 1e-9);
    }

    #[test]
    fn a_stalled_servo_heats_up_and_trips_the_overload_detector() {
        let mut s = ServoPhysics::new(xm430(), 0.0);
        let far = ControlInputs {
            profile_velocity_ticks_s: 0.0,
            ..inputs(4000.0)
        };
        let mut tripped_at = None;
        for k in 0..120_000 {
            s.drive(&far, 0.0, 0.0, 0.001);
            if tripped_at.is_none() && s.overloaded() {
                tripped_at = Some(k);
            }
        }
        assert_eq!(tripped_at, Some(999));
        // 27.6 W of heat: past 80 °C within two minutes.
        assert!(s.temperature_c() > 80.0, "{}", s.temperature_c());
        // Idle: it cools.
        let hot = s.temperature_c();
        for _ in 0..10_000 {
            s.idle(0.0, 0.001);
        }
        assert!(s.temperature_c() < hot);
    }
}
