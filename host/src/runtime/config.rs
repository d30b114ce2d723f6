//! The runtime's configuration: one TOML file for the robot, the bus, the model, the rates and
//! the limits; command-line flags override it (`conductor config show` prints the result).
//!
//! ```toml
//! robot = "conductor"        # a bundled robot, or an MJCF/URDF path (servo map beside it)
//! bus = "sim"                # the simulator on a pseudo-terminal, or a serial port path
//! model = "bundled"          # the bundled streaming generator, or an ONNX path
//! map = "robot.map.toml"    # the retarget map (default: NAME.map.toml beside the robot, or found)
//! method = "bone-direction"  # retargeting: bone-direction | wrist-position | planar
//! seed = 0                   # the generator's noise seed
//!
//! [rates]
//! control_hz = 100.0         # the control loop (Sync Write + Sync Read each cycle)
//!
//! [sync]
//! mode = "beats"             # strokes locked to the tracked beats, or "none"
//! tracker = "network"        # the trackers follow the beat network, or "onsets" (the onset function)
//! # beat_network = "beats.onnx"  # the network's trackers follow this one (default: the bundled ones)
//! # min_bpm = 40.0            # the slowest tempo tracked (default: the trackers' own)
//! # max_bpm = 120.0           # the fastest: below running subdivisions taken for beats
//! servo_lag_s = 0.05         # commands lead the music by the servos' response lag
//! live_margin_s = 0.03       # live input: how far behind the newest keypoints the loop plays
//!
//! [safety]
//! soft_start_s = 2.0         # ramp from the present pose
//! soft_stop_s = 1.5          # ramp to the rest pose, then torque off
//! watchdog_s = 0.5           # a stage silent this long stops the run
//! max_keypoint_step = 0.2    # image units a keypoint may move in one 30 Hz frame
//! keypoint_smoothing_s = 0.05  # centred Gaussian on the keypoints (0: none)
//! max_failed_cycles = 25     # consecutive cycles without a servo's answer before stopping
//! retarget_within_limits = true  # the retargeter plans within the servos' speed (false: the limiter alone)
//!
//! [limits]                   # tighten the servo map's limits (never loosen)
//! velocity_scale = 1.0       # of each joint's maximum speed
//! acceleration_scale = 1.0
//! [limits.joint.right_elbow] # a narrower range, degrees
//! min_deg = 0.0
//! max_deg = 120.0
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use conductor_models::beats::state_space::{FASTEST_ALLOWED_BPM, SLOWEST_ALLOWED_BPM};
use conductor_models::beats::{Evidence, TempoRange, TempoRangeError};
use firmware_shared::safety::JointLimits;
use serde::{Deserialize, Serialize};

/// Why a configuration cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConductConfigError {
    /// The file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a valid configuration (the TOML parser's message has the line).
    #[error("{}: {message}", origin.display())]
    Parse {
        /// The file.
        origin: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A value is out of its range.
    #[error("{}: {field} = {value}: {expected}", origin.display())]
    Value {
        /// The file (or the command line).
        origin: PathBuf,
        /// The field.
        field: String,
        /// The value given.
        value: String,
        /// What it must be.
        expected: String,
    },
}

/// How keypoints become joint angles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum MethodName {
    /// Upper arm and forearm point where the conductor's do (lifted to 3D); on arms of three
    /// joints, the elbow and the wrist in least squares.
    #[default]
    BoneDirection,
    /// The wrist goes where the conductor's is, scaled to the robot's arm length.
    WristPosition,
    /// Bone directions in the frontal plane only.
    Planar,
}

impl MethodName {
    /// The retargeting method.
    pub fn method(self) -> conductor_kinematics::retarget::Method {
        use conductor_kinematics::retarget::Method;
        match self {
            MethodName::BoneDirection => Method::BoneDirection,
            MethodName::WristPosition => Method::WristPosition,
            MethodName::Planar => Method::Planar,
        }
    }
}

/// `[rates]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rates {
    /// The control loop's rate, Hz.
    pub control_hz: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Self { control_hz: 100.0 }
    }
}

/// `[sync]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sync {
    /// Whether the strokes are locked to the music's tracked beats.
    pub mode: SyncMode,
    /// What the beat trackers follow.
    pub tracker: BeatTracker,
    /// The beat network the trackers follow when `tracker = "network"` (ONNX, as
    /// `conductor-train export-beats` writes it); without it, the bundled ones. One that hears
    /// past each beat serves whole files, and the bundled causal network the live path.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub beat_network: Option<PathBuf>,
    /// The slowest tempo the trackers consider, beats per minute; without it, theirs (40).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_bpm: Option<f64>,
    /// The fastest tempo the trackers consider, beats per minute; without it, theirs (180 on
    /// the network, 220 on onsets). A piece beaten at twice the tempo one would conduct (its
    /// running subdivisions taken for beats) is beaten at its beat with a bound below them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_bpm: Option<f64>,
    /// The servos' response lag, s: commands lead the music by it (measured on the bundled
    /// robot in the simulator by `conductor bench --conduct`; each run reports its own).
    pub servo_lag_s: f64,
    /// Live input: how far behind the newest keypoint frame the loop plays, s (covers the
    /// jitter of inference and scheduling).
    pub live_margin_s: f64,
}

impl Default for Sync {
    fn default() -> Self {
        Self {
            mode: SyncMode::Beats,
            tracker: BeatTracker::default(),
            beat_network: None,
            min_bpm: None,
            max_bpm: None,
            servo_lag_s: 0.05,
            live_margin_s: 0.03,
        }
    }
}

impl Sync {
    /// The tempi the trackers consider: theirs, narrowed by `min_bpm` and `max_bpm`.
    pub fn tempo_range(&self) -> Result<TempoRange, TempoRangeError> {
        TempoRange::for_evidence_within(self.tracker.evidence(), self.min_bpm, self.max_bpm)
    }
}

/// How the strokes are timed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SyncMode {
    /// Each stroke of the right hand moved onto a beat of the music (`conductor_models::beats`),
    /// the network's shape and size kept: for a file, the beats tracked over the whole file;
    /// live, the network's latest strokes onto the beats the causal tracker predicts.
    #[default]
    Beats,
    /// The network's own timing.
    None,
}

/// What the beat trackers follow (`conductor_models::beats`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum BeatTracker {
    /// The onset function of the generator's own mel frames (spectral flux).
    Onsets,
    /// The bundled beat network's activations (tract; streamed on the live path).
    #[default]
    Network,
}

impl BeatTracker {
    /// The activations' kind, as the trackers count them.
    pub fn evidence(self) -> Evidence {
        match self {
            BeatTracker::Onsets => Evidence::Onsets,
            BeatTracker::Network => Evidence::Network,
        }
    }
}

/// `[safety]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Safety {
    /// The ramp from the present pose into the music, s.
    pub soft_start_s: f64,
    /// The ramp to the rest pose before the torque goes off, s.
    pub soft_stop_s: f64,
    /// A stage (inference, the bus) silent this long stops the run, s.
    pub watchdog_s: f64,
    /// How far a keypoint may move in one 30 Hz frame, image units (the shoulders are 0.2
    /// apart); a frame that moves further is rejected and the last good one held.
    pub max_keypoint_step: f64,
    /// Standard deviation of the centred Gaussian that smooths the keypoints, s: the network's
    /// frame-to-frame jitter would otherwise become accelerations the limiter must cut (live
    /// input waits twice this for the frames it needs).
    pub keypoint_smoothing_s: f64,
    /// Consecutive control cycles without a servo's answer before the run stops.
    pub max_failed_cycles: u32,
    /// The retargeter keeps every cycle's targets within 95 % of the servos' speed and
    /// acceleration bounds, the other joints of an arm making up for one held back, so that
    /// the limiter rarely shapes the motion; `false` leaves the shaping to the limiter alone.
    pub retarget_within_limits: bool,
}

impl Default for Safety {
    fn default() -> Self {
        Self {
            soft_start_s: 2.0,
            soft_stop_s: 1.5,
            watchdog_s: 0.5,
            max_keypoint_step: 0.2,
            keypoint_smoothing_s: 0.05,
            max_failed_cycles: 25,
            retarget_within_limits: true,
        }
    }
}

/// A narrower range for one joint, degrees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointRange {
    /// Lowest angle, degrees.
    pub min_deg: f32,
    /// Highest angle, degrees.
    pub max_deg: f32,
}

/// `[limits]`: tightening of the servo map's limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Factor (0, 1] on every joint's maximum speed.
    pub velocity_scale: f32,
    /// Factor (0, 1] on every joint's maximum acceleration.
    pub acceleration_scale: f32,
    /// Narrower ranges by joint name.
    pub joint: BTreeMap<String, JointRange>,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            velocity_scale: 1.0,
            acceleration_scale: 1.0,
            joint: BTreeMap::new(),
        }
    }
}

/// Where the servos are: `bus = "sim"` or a serial port's path.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "String", into = "String")]
pub enum BusChoice {
    /// The simulator, served on a pseudo-terminal.
    Sim,
    /// A serial port (a U2D2 or any USB–RS-485 adapter).
    Port(PathBuf),
}

impl From<String> for BusChoice {
    fn from(text: String) -> Self {
        if text == "sim" {
            Self::Sim
        } else {
            Self::Port(PathBuf::from(text))
        }
    }
}

impl From<BusChoice> for String {
    fn from(bus: BusChoice) -> Self {
        bus.to_string()
    }
}

impl std::fmt::Display for BusChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sim => f.write_str("sim"),
            Self::Port(path) => write!(f, "{}", path.display()),
        }
    }
}

/// Which generator runs: `model = "bundled"` or an ONNX file's path.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "String", into = "String")]
pub enum ModelChoice {
    /// The bundled streaming generator.
    Bundled,
    /// An ONNX generator (a streaming one: see `models/README.md`).
    File(PathBuf),
}

impl From<String> for ModelChoice {
    fn from(text: String) -> Self {
        if text == "bundled" {
            Self::Bundled
        } else {
            Self::File(PathBuf::from(text))
        }
    }
}

impl From<ModelChoice> for String {
    fn from(model: ModelChoice) -> Self {
        match model {
            ModelChoice::Bundled => "bundled".into(),
            ModelChoice::File(path) => path.display().to_string(),
        }
    }
}

/// The whole configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConductConfig {
    /// A bundled robot's name, or an MJCF/URDF path.
    pub robot: String,
    /// The retarget map (TOML); `None`: `NAME.map.toml` beside the description, or the one
    /// found from it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map: Option<PathBuf>,
    /// The simulator, or a serial port.
    pub bus: BusChoice,
    /// The bus's baud rate, bit/s (default: the servo map's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baud: Option<u32>,
    /// The bundled generator, or an ONNX file.
    pub model: ModelChoice,
    /// The retargeting method.
    pub method: MethodName,
    /// The generator's noise seed.
    pub seed: u64,
    /// Rates.
    pub rates: Rates,
    /// Synchronisation.
    pub sync: Sync,
    /// Safety.
    pub safety: Safety,
    /// Limits.
    pub limits: Limits,
}

impl Default for ConductConfig {
    fn default() -> Self {
        Self {
            robot: "conductor".into(),
            map: None,
            bus: BusChoice::Sim,
            baud: None,
            model: ModelChoice::Bundled,
            method: MethodName::default(),
            seed: 0,
            rates: Rates::default(),
            sync: Sync::default(),
            safety: Safety::default(),
            limits: Limits::default(),
        }
    }
}

impl ConductConfig {
    /// Reads a configuration file (missing fields take their defaults). Relative paths in it
    /// (a robot description, a serial port, a model) are taken from the file's folder, as
    /// Cargo takes a manifest's.
    pub fn load(path: &Path) -> Result<Self, ConductConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConductConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut config = Self::parse(&text, path)?;
        let folder = path.parent().unwrap_or(Path::new(""));
        config.resolve_against(folder);
        Ok(config)
    }

    /// The file's configuration ([`Self::load`]), or the defaults where there is no file, with
    /// the name of where it came from (the path, or "the defaults") for messages.
    pub fn load_or_default(path: Option<&Path>) -> Result<(Self, PathBuf), ConductConfigError> {
        match path {
            Some(path) => Ok((Self::load(path)?, path.to_path_buf())),
            None => Ok((Self::default(), PathBuf::from("the defaults"))),
        }
    }

    /// Makes the relative paths absolute against `folder`. A robot given by a bundled name
    /// stays as it is.
    fn resolve_against(&mut self, folder: &Path) {
        let resolve = |path: &Path| {
            if path.is_relative() {
                folder.join(path)
            } else {
                path.to_path_buf()
            }
        };
        if let BusChoice::Port(port) = &mut self.bus {
            *port = resolve(port);
        }
        if let ModelChoice::File(file) = &mut self.model {
            *file = resolve(file);
        }
        if let Some(map) = &mut self.map {
            *map = resolve(map);
        }
        if let Some(network) = &mut self.sync.beat_network {
            *network = resolve(network);
        }
        let robot = Path::new(&self.robot);
        if !crate::robot::is_bundled(&self.robot) && robot.is_relative() {
            self.robot = resolve(robot).display().to_string();
        }
    }

    /// Parses a configuration; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConductConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConductConfigError::Parse {
            origin: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        config.validate(origin)?;
        Ok(config)
    }

    /// The configuration as TOML.
    pub fn to_toml(&self) -> String {
        // Plain data with string keys: serialisation cannot fail.
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Whether the bus is the simulator.
    pub fn is_sim(&self) -> bool {
        self.bus == BusChoice::Sim
    }

    /// The model file, if not the bundled one.
    pub fn model_path(&self) -> Option<&Path> {
        match &self.model {
            ModelChoice::Bundled => None,
            ModelChoice::File(path) => Some(path),
        }
    }

    /// Checks every value's range; `origin` names the file (or the command line).
    pub fn validate(&self, origin: &Path) -> Result<(), ConductConfigError> {
        let bad = |field: &str, value: String, expected: &str| {
            Err(ConductConfigError::Value {
                origin: origin.to_path_buf(),
                field: field.into(),
                value,
                expected: expected.into(),
            })
        };
        if let (Some(network), BeatTracker::Onsets) = (&self.sync.beat_network, self.sync.tracker) {
            return bad(
                "sync.beat_network",
                network.display().to_string(),
                "no beat network with tracker = \"onsets\" (the onsets' trackers follow none)",
            );
        }
        if let Err(e) = self.sync.tempo_range() {
            return bad(
                "sync.min_bpm … sync.max_bpm",
                format!("{} … {}", e.slowest_bpm, e.fastest_bpm),
                &format!(
                    "{SLOWEST_ALLOWED_BPM} ≤ min_bpm < max_bpm ≤ {FASTEST_ALLOWED_BPM} BPM, their \
                     beats at least one 90 Hz frame apart in length"
                ),
            );
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if !(positive(self.rates.control_hz) && self.rates.control_hz <= 1000.0) {
            return bad(
                "rates.control_hz",
                self.rates.control_hz.to_string(),
                "between 0 and 1000 Hz",
            );
        }
        for (field, value, upper) in [
            ("sync.servo_lag_s", self.sync.servo_lag_s, 1.0),
            ("sync.live_margin_s", self.sync.live_margin_s, 2.0),
            ("safety.soft_start_s", self.safety.soft_start_s, 60.0),
            ("safety.soft_stop_s", self.safety.soft_stop_s, 60.0),
            (
                "safety.keypoint_smoothing_s",
                self.safety.keypoint_smoothing_s,
                0.5,
            ),
        ] {
            if !(non_negative(value) && value <= upper) {
                return bad(
                    field,
                    value.to_string(),
                    &format!("between 0 and {upper} s"),
                );
            }
        }
        if !(positive(self.safety.watchdog_s) && self.safety.watchdog_s <= 10.0) {
            return bad(
                "safety.watchdog_s",
                self.safety.watchdog_s.to_string(),
                "between 0 and 10 s",
            );
        }
        if !positive(self.safety.max_keypoint_step) {
            return bad(
                "safety.max_keypoint_step",
                self.safety.max_keypoint_step.to_string(),
                "positive (image units)",
            );
        }
        if self.safety.max_failed_cycles == 0 {
            return bad("safety.max_failed_cycles", "0".into(), "at least 1");
        }
        for (field, value) in [
            ("limits.velocity_scale", self.limits.velocity_scale),
            ("limits.acceleration_scale", self.limits.acceleration_scale),
        ] {
            if !(value.is_finite() && value > 0.0 && value <= 1.0) {
                return bad(
                    field,
                    value.to_string(),
                    "in (0, 1]: the limits can be tightened, never loosened",
                );
            }
        }
        for (name, range) in &self.limits.joint {
            if !(range.min_deg.is_finite() && range.max_deg.is_finite())
                || range.min_deg >= range.max_deg
            {
                return bad(
                    &format!("limits.joint.{name}"),
                    format!("{} … {} deg", range.min_deg, range.max_deg),
                    "min_deg below max_deg",
                );
            }
        }
        if self.baud == Some(0) {
            return bad("baud", "0".into(), "positive");
        }
        Ok(())
    }

    /// The servo map's limits (in its joint order, named by `names`) tightened by `[limits]`.
    /// A narrower range must lie within the map's; a joint the map lacks is an error.
    pub fn tighten(
        &self,
        limits: &[JointLimits],
        names: &[&str],
        origin: &Path,
    ) -> Result<Vec<JointLimits>, ConductConfigError> {
        let mut out = limits.to_vec();
        for l in &mut out {
            l.max_velocity_rad_s *= self.limits.velocity_scale;
            l.max_acceleration_rad_s2 *= self.limits.acceleration_scale;
        }
        for (name, range) in &self.limits.joint {
            let field = format!("limits.joint.{name}");
            let Some(index) = names.iter().position(|n| n == name) else {
                return Err(ConductConfigError::Value {
                    origin: origin.to_path_buf(),
                    field,
                    value: name.clone(),
                    expected: format!("one of the robot's joints: {}", names.join(", ")),
                });
            };
            let (low, high) = (range.min_deg.to_radians(), range.max_deg.to_radians());
            let l = &mut out[index];
            if low < l.min_rad - 1e-6 || high > l.max_rad + 1e-6 {
                return Err(ConductConfigError::Value {
                    origin: origin.to_path_buf(),
                    field,
                    value: format!("{} … {} deg", range.min_deg, range.max_deg),
                    expected: format!(
                        "within the servo map's {:.1} … {:.1} deg (limits can be tightened, never loosened)",
                        l.min_rad.to_degrees(),
                        l.max_rad.to_degrees()
                    ),
                });
            }
            l.min_rad = low;
            l.max_rad = high;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_example_parses_and_round_trips() {
        let doc = include_str!("config.rs")
            .lines()
            .skip_while(|l| !l.starts_with("//! ```toml"))
            .skip(1)
            .take_while(|l| !l.starts_with("//! ```"))
            .map(|l| l.trim_start_matches("//!").trim_start())
            .collect::<Vec<_>>()
            .join("\n");
        let config = ConductConfig::parse(&doc, Path::new("doc")).expect("the example parses");
        assert_eq!(config.limits.joint["right_elbow"].max_deg, 120.0);
        assert_eq!(config.sync.servo_lag_s, 0.05);
        let again = ConductConfig::parse(&config.to_toml(), Path::new("again")).expect("parses");
        assert_eq!(again, config);
        assert_eq!(
            ConductConfig::parse("", Path::new("empty")).ok(),
            Some(ConductConfig::default())
        );
    }

    #[test]
    fn bad_values_and_loosened_limits_are_refused_by_name() {
        let err = ConductConfig::parse("[rates]\ncontrol_hz = -1", Path::new("c.toml"))
            .expect_err("negative rate");
        assert!(err.to_string().contains("rates.control_hz"), "{err}");
        let err = ConductConfig::parse("[limits]\nvelocity_scale = 1.5", Path::new("c.toml"))
            .expect_err("loosened");
        assert!(err.to_string().contains("never loosened"), "{err}");
        let err = ConductConfig::parse("robots = 'x'", Path::new("c.toml")).expect_err("typo");
        assert!(err.to_string().contains("c.toml"), "{err}");
        // A beat network the onset function's trackers would not follow is refused, not ignored.
        let err = ConductConfig::parse(
            "[sync]\ntracker = 'onsets'\nbeat_network = 'b.onnx'",
            Path::new("c.toml"),
        )
        .expect_err("network with onsets");
        assert!(err.to_string().contains("sync.beat_network"), "{err}");
        // A tempo range the trackers cannot search.
        for range in [
            "max_bpm = 500.0",
            "min_bpm = 150.0\nmax_bpm = 120.0",
            "min_bpm = nan",
        ] {
            let err = ConductConfig::parse(&format!("[sync]\n{range}"), Path::new("c.toml"))
                .expect_err(range);
            assert!(
                err.to_string().contains("sync.min_bpm … sync.max_bpm"),
                "{err}"
            );
        }
        let narrowed = ConductConfig::parse("[sync]\nmax_bpm = 120.0", Path::new("c.toml"))
            .expect("a narrower range");
        let range = narrowed.sync.tempo_range().expect("valid");
        assert_eq!((range.slowest_bpm(), range.fastest_bpm()), (40.0, 120.0));

        let limits = [JointLimits {
            min_rad: -1.0,
            max_rad: 1.0,
            max_velocity_rad_s: 4.0,
            max_acceleration_rad_s2: 20.0,
        }];
        let mut config = ConductConfig::default();
        config.limits.velocity_scale = 0.5;
        config.limits.joint.insert(
            "elbow".into(),
            JointRange {
                min_deg: -10.0,
                max_deg: 10.0,
            },
        );
        let tight = config
            .tighten(&limits, &["elbow"], Path::new("c"))
            .expect("narrower");
        assert_eq!(tight[0].max_velocity_rad_s, 2.0);
        assert!((tight[0].max_rad - 10f32.to_radians()).abs() < 1e-6);
        config.limits.joint.get_mut("elbow").expect("set").max_deg = 90.0;
        let err = config
            .tighten(&limits, &["elbow"], Path::new("c"))
            .expect_err("wider than the map");
        assert!(err.to_string().contains("never loosened"), "{err}");
    }

    #[test]
    fn the_bus_and_the_model_are_choices_and_a_file_s_paths_are_its_folder_s() {
        let config = ConductConfig::parse(
            "bus = '/dev/ttyUSB0'\nmodel = 'nets/g.onnx'\nrobot = 'conductor'",
            Path::new("c.toml"),
        )
        .expect("parses");
        assert_eq!(config.bus, BusChoice::Port("/dev/ttyUSB0".into()));
        assert_eq!(config.model, ModelChoice::File("nets/g.onnx".into()));
        assert!(!config.is_sim());
        assert_eq!(config.model_path(), Some(Path::new("nets/g.onnx")));
        let text = config.to_toml();
        assert!(text.contains("bus = \"/dev/ttyUSB0\""), "{text}");
        assert_eq!(
            ConductConfig::parse(&text, Path::new("again")).ok(),
            Some(config)
        );
        let defaults = ConductConfig::default();
        assert!(defaults.is_sim() && defaults.model_path().is_none());
        assert!(defaults.to_toml().contains("model = \"bundled\""));

        // Loaded from a file, relative paths are the file's folder's; absolute ones and a
        // bundled robot's name stay as they are.
        let dir = tempfile::tempdir().expect("temporary folder");
        let path = dir.path().join("stage.toml");
        std::fs::write(
            &path,
            "bus = '/dev/ttyUSB0'\nmodel = 'nets/g.onnx'\nrobot = 'arms/mine.xml'\n\
             [sync]\nbeat_network = 'nets/beats.onnx'",
        )
        .expect("written");
        let loaded = ConductConfig::load(&path).expect("loads");
        assert_eq!(
            loaded.model_path(),
            Some(dir.path().join("nets/g.onnx").as_path())
        );
        assert_eq!(
            loaded.sync.beat_network,
            Some(dir.path().join("nets/beats.onnx"))
        );
        assert_eq!(Path::new(&loaded.robot), dir.path().join("arms/mine.xml"));
        assert_eq!(loaded.bus, BusChoice::Port("/dev/ttyUSB0".into()));
        std::fs::write(&path, "robot = 'conductor-3dof'").expect("written");
        assert_eq!(
            ConductConfig::load(&path).expect("loads").robot,
            "conductor-3dof"
        );
    }
}
