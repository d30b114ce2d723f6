//! Command-line options of `conductor`.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Make a robot conduct the music it hears.
#[derive(Debug, Parser)]
#[command(name = "conductor", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Conduct: the music (the bundled demo, a file, or a microphone) to the robot's servos
    /// (the simulator by default), recorded with a page to watch it.
    Conduct(ConductArgs),
    /// The runtime's configuration.
    Config(ConfigArgs),
    /// Write a recording's page (the audio with the keypoint figure and the robot side by
    /// side) and its beat-alignment plot.
    Render(RenderArgs),
    /// Compute the network's mel features of an audio file: (T90, 128) float32 .npy.
    Mel(MelArgs),
    /// Generate a conductor's motion for a whole piece: (T30, 13, 2) float32 .npy at 30 Hz.
    Generate(GenerateArgs),
    /// Track the beats of an audio file: beats, downbeats, tempo curve (JSON).
    Beats(BeatsArgs),
    /// Measure the runtime against the Python references (librosa, onnxruntime), one thread each.
    Bench(BenchArgs),
    /// Find, inspect and move Dynamixel servos.
    Servos(ServosArgs),
    /// Retarget keypoints to a robot's joint angles: (T, joints) float32 .npy, radians.
    Retarget(RetargetArgs),
    /// Show the robots: bundled ones, or any MJCF or URDF file.
    Robot(RobotArgsCommand),
    /// The simulator: virtual servos on a pseudo-terminal driving the robot's physics.
    Sim(SimArgs),
    /// Listen to a file played in real time, or to a microphone: streaming features and the
    /// pulsed generator, with live status and the keypoints recorded.
    Listen(ListenArgs),
    /// List the audio input and output devices.
    Devices,
    /// Compare a generated motion with the true one: the paper's MSE, RDE, SCE, SD and SDP, and
    /// with --beats the beat alignment of both; prints JSON.
    Eval(EvalArgs),
}

/// Settings that override the configuration file.
#[derive(Debug, Args, Default)]
pub struct ConfigOverrides {
    /// The configuration (TOML; see `conductor config show` for every field).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A bundled robot's name, or an MJCF/URDF path (its servo map beside it).
    #[arg(long)]
    pub robot: Option<String>,
    /// The retarget map (TOML, as `conductor robot map` writes; default: NAME.map.toml beside
    /// the robot's file, or the map found from its names and tree).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// `sim` (the simulator on a pseudo-terminal) or a serial port (/dev/ttyUSB0).
    #[arg(long)]
    pub bus: Option<String>,
    /// The bus's baud rate, bit/s (default: the servo map's).
    #[arg(long)]
    pub baud: Option<u32>,
    /// A streaming ONNX generator (default: the bundled one).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// How keypoints become joint angles.
    #[arg(long, value_enum)]
    pub method: Option<conductor_host::runtime::config::MethodName>,
    /// The control loop's rate, Hz.
    #[arg(long)]
    pub control_hz: Option<f64>,
    /// The servos' response lag the commands lead by, s.
    #[arg(long)]
    pub servo_lag_s: Option<f64>,
    /// `beats`: every stroke locked to a beat of the music, tracked over the whole file, or
    /// live predicted by the causal tracker (the default); `none`: the network's own timing.
    #[arg(long, value_enum)]
    pub sync: Option<conductor_host::runtime::config::SyncMode>,
    /// What the beat trackers follow: `network` (the bundled beat network, the default) or
    /// `onsets` (the onset function: better on plain music with audible half-beats at slow
    /// tempi, which the network beats twice as fast; README "Keeping time").
    #[arg(long, value_enum)]
    pub tracker: Option<conductor_host::runtime::config::BeatTracker>,
    /// The beat network the tracker follows (ONNX, as `conductor-train export-beats` writes
    /// it) instead of the bundled ones; only with the network's tracker (`sync.beat_network`).
    /// One that hears past each beat (`train-beats --lookahead-frames`) serves whole files,
    /// and the bundled causal network the live path.
    #[arg(long)]
    pub beat_network: Option<PathBuf>,
    /// The slowest tempo the trackers consider, beats per minute (`sync.min_bpm`; theirs: 40).
    #[arg(long)]
    pub min_bpm: Option<f64>,
    /// The fastest tempo the trackers consider, beats per minute (`sync.max_bpm`; theirs: 180
    /// on the network): below a piece's running subdivisions, so that they are not taken for
    /// its beat.
    #[arg(long)]
    pub max_bpm: Option<f64>,
    /// The generator's noise seed.
    #[arg(long)]
    pub seed: Option<u64>,
}

/// `conductor conduct`.
#[derive(Debug, Args)]
#[command(after_long_help = "\
SAFETY
  The torque comes on at the present pose and ramps into the music (soft start); at the end of
  the music, on Ctrl-C, when inference stalls (watchdog) or a servo faults, the arm ramps to its
  rest pose (soft stop) and the torque goes off. Every command passes the safety limiter; NaN or
  wild keypoint frames are rejected and the last good one held.

RECORDING
  DIR gets the keypoints, the commanded and measured joints (npy), an MCAP log for Foxglove,
  report.json (beat alignment, limit hits, dropped frames, latency budget), view.html and
  beats.png. See host/src/record/recording.rs for the layout.")]
pub struct ConductArgs {
    /// Audio file (wav, flac, mp3, ogg/vorbis); default: the bundled demo piece.
    #[arg(conflicts_with = "mic")]
    pub audio: Option<PathBuf>,
    /// Listen to a microphone instead: the default input, or the one named (`conductor
    /// devices`); runs until Ctrl-C or --duration.
    #[arg(long, num_args = 0..=1)]
    pub mic: Option<Option<String>>,
    /// Play the file (or the demo) in real time through the live path, as a microphone would
    /// hear it: causal features, beats predicted by the causal tracker, the live lock.
    #[arg(long, conflicts_with = "mic")]
    pub live: bool,
    /// Play the music through this output device (see `conductor devices`) instead of the
    /// default one.
    #[arg(long, conflicts_with_all = ["mic", "live", "no_play"])]
    pub output: Option<String>,
    /// Conduct in silence: do not play the music (headless runs).
    #[arg(long)]
    pub no_play: bool,
    /// The file's beats (beats.json), for the beat alignment; default: NAME.beats.json or
    /// beats.json beside the file.
    #[arg(long, conflicts_with = "mic")]
    pub beats: Option<PathBuf>,
    /// Configuration and its overrides.
    #[command(flatten)]
    pub settings: ConfigOverrides,
    /// The recording's folder (default: conductor-recording, or -2, -3 … if taken).
    #[arg(long, conflicts_with = "no_record")]
    pub record: Option<PathBuf>,
    /// Record nothing.
    #[arg(long)]
    pub no_record: bool,
    /// Stop after this many seconds of music.
    #[arg(long)]
    pub duration: Option<f64>,
    /// A fault scenario for the simulator (TOML, as `conductor sim serve --faults`).
    #[arg(long)]
    pub faults: Option<PathBuf>,
}

/// `conductor config`.
#[derive(Debug, Args)]
pub struct ConfigArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: ConfigCommand,
}

/// The `conductor config` subcommands.
#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// Print the effective configuration (defaults, the file, then the flags) as TOML.
    Show(ConfigOverrides),
}

/// `conductor render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// A recording folder (`conductor conduct --record DIR`).
    pub recording: PathBuf,
    /// The page to write (default: DIR/view.html); the plot goes beside it as beats.png.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

/// `conductor eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The generated motion, (T, 13, 2) .npy at 30 Hz.
    pub predicted: PathBuf,
    /// The true motion, same shape (at least 256 frames, 8.5 s, for RDE).
    pub truth: PathBuf,
    /// The piece's beats (beats.json: {"beats": [seconds, ...]}), for the beat alignment.
    #[arg(long)]
    pub beats: Option<PathBuf>,
}

/// How the streaming features reference their decibels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ReferenceArg {
    /// The file's loudest band power, read before playing: the features equal the offline ones.
    File,
    /// A peak follower (30 s time constant), as for a live microphone.
    Follow,
}

/// `conductor listen`.
#[derive(Debug, Args)]
#[command(after_long_help = "\
LATENCY
  The official network looks 8.8 s ahead: a keypoint frame comes out once the audio 8.8 s past
  it has been heard. The status line and the summary give what comes on top of that: the
  features (STFT window), the inference of each 30 Hz frame, and the scheduling.")]
pub struct ListenArgs {
    /// Audio file (wav, flac, mp3, ogg/vorbis), played in real time.
    #[arg(required_unless_present = "mic", conflicts_with = "mic")]
    pub audio: Option<PathBuf>,
    /// Listen to a microphone instead: the default input, or the one named (see
    /// `conductor devices`); runs until Ctrl-C.
    #[arg(long, num_args = 0..=1)]
    pub mic: Option<Option<String>>,
    /// ONNX generator; default: the bundled streaming model (0.47 s of lookahead), or with
    /// --lookahead-s the bundled offline one.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Noise seed: the same noise as `conductor generate --seed`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The features' dB reference.
    #[arg(long, value_enum, default_value_t = ReferenceArg::File)]
    pub reference: ReferenceArg,
    /// A shorter lookahead than the network's 8.8 s: the offline network on a sliding window
    /// that ends at the newest audio, keeping this many seconds of future (quality drops).
    #[arg(long, conflicts_with = "mic")]
    pub lookahead_s: Option<usize>,
    /// The sliding window's length, s (with --lookahead-s).
    #[arg(long, default_value_t = 12, requires = "lookahead_s")]
    pub window_s: usize,
    /// Play faster than real time (for tests): 1 is real time.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Write the keypoints, (T, 13, 2) float32 at 30 Hz.
    #[arg(long)]
    pub record: Option<PathBuf>,
}

/// `conductor sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: SimCommand,
}

/// The `conductor sim` subcommands.
#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Serve the robot's virtual servos on a pseudo-terminal: prints its path on the first line
    /// of stdout, then answers Protocol 2.0 until Ctrl-C (or --duration).
    Serve(SimServeArgs),
}

/// `conductor sim serve`.
#[derive(Debug, Args)]
#[command(after_long_help = "\
FAULTS
  A scenario file gives random wire faults and timed events:
    seed = 7
    [wire]
    crc_error_rate = 0.01     # fraction of answers with a wrong CRC
    corrupt_byte_rate = 0.001 # chance that each answer byte has a bit flipped
    drop_rate = 0.01          # fraction of answers never sent
    late_reply_rate = 0.01    # fraction of answers sent late ...
    late_reply_ms = 20.0      # ... by this much
    [[event]]
    at_s = 5.0                # simulated seconds from the first write (the torque on)
    servo = 3
    fault = \"overheat\"       # overheat | overload | vanish | reappear | close-port
  The --*-rate flags override the file's [wire] values.

RECORD
  --record DIR writes, at the physics rate: time_s.npy (T,), joints_rad.npy, velocities_rad_s.npy
  and torques_nm.npy (T, joints), and joints.json with the joint names.")]
pub struct SimServeArgs {
    /// Robot: a bundled name (conductor, conductor-3dof, robotis-op3) or an MJCF file with its servo map.
    #[arg(long, default_value = "conductor")]
    pub robot: String,
    /// Baud rate whose wire timing the answers follow.
    #[arg(long, default_value_t = 1_000_000)]
    pub baud: u32,
    /// Fault scenario (TOML, see below).
    #[arg(long)]
    pub faults: Option<PathBuf>,
    /// Fraction of answers with a wrong CRC.
    #[arg(long)]
    pub crc_error_rate: Option<f64>,
    /// Chance that each answer byte has a bit flipped.
    #[arg(long)]
    pub corrupt_byte_rate: Option<f64>,
    /// Fraction of answers never sent.
    #[arg(long)]
    pub drop_rate: Option<f64>,
    /// Fraction of answers sent late.
    #[arg(long)]
    pub late_reply_rate: Option<f64>,
    /// How late a late answer is, ms.
    #[arg(long)]
    pub late_reply_ms: Option<f64>,
    /// Record the true joint state into this folder when the run ends.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
}

/// `conductor retarget`.
#[derive(Debug, Args)]
#[command(after_long_help = "\
LEFT AND RIGHT
  The camera faces the conductor, so the image's left is the conductor's right. The conductor's
  right arm (the COCO right_* keypoints, on the image's left) drives the robot's right_* joints:
  the robot stands where the conductor stands, facing the audience.

OUTPUT
  JOINTS.npy holds (T, joints) float32 radians at 30 Hz in the robot's joint order; JOINTS.json
  beside it names the joints. Every angle is inside its joint's range; frames with NaN keypoints
  hold the previous pose; unreachable targets give the nearest pose and are counted in the report.")]
pub struct RetargetArgs {
    /// Keypoints: (T, 13, 2) float32 .npy at 30 Hz, as `conductor generate` writes.
    pub motion: PathBuf,
    /// Robot: a bundled name (conductor, conductor-3dof, robotis-op3) or an MJCF or URDF file.
    #[arg(long, default_value = "conductor")]
    pub robot: String,
    /// The retarget map (default: NAME.map.toml beside the robot's file, or the map found).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// How keypoints become joint angles.
    #[arg(long, value_enum, default_value = "bone-direction")]
    pub method: conductor_host::runtime::config::MethodName,
    /// Output .npy file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Write the metrics (reprojection and bone-direction errors, limits, speeds, beat timing) as JSON.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Output rate, Hz: the 30 Hz keypoints interpolated in time as the control loop samples
    /// them (100 is its rate).
    #[arg(long, default_value_t = 30.0)]
    pub rate_hz: f64,
    /// Smooth the keypoints first by a centred Gaussian of this standard deviation, s, as the
    /// control loop does (0.05 there).
    #[arg(long, default_value_t = 0.0)]
    pub smoothing_s: f64,
    /// Keep every step within the speed and acceleration bounds of the robot's servo map, as
    /// `conduct` does (the report then compares with the unbounded motion).
    #[arg(long)]
    pub within_servos: bool,
}

/// `conductor robot`.
#[derive(Debug, Args)]
pub struct RobotArgsCommand {
    /// What to do.
    #[command(subcommand)]
    pub command: RobotCommand,
}

/// The `conductor robot` subcommands.
#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// List the bundled robots.
    List,
    /// Print a robot's tree, joint limits and servo map.
    Show {
        /// A bundled name (conductor, conductor-3dof, robotis-op3) or an MJCF or URDF file.
        robot: String,
    },
    /// Find a robot's retarget map (shoulders, elbows, wrists, arm and head joints), say why
    /// each part was chosen, and write it as TOML (stdout, or -o; `conduct` and `retarget`
    /// read NAME.map.toml beside NAME.xml/NAME.urdf, or --map).
    Map {
        /// A bundled name or an MJCF or URDF file.
        robot: String,
        /// Write the map here instead of printing it.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Write a starting servo map: one servo per joint of the arms and head (the joints the
    /// retarget map moves; --all: every joint), IDs in tree order, each range centred on the
    /// servo's travel, directions from the joint axes (stdout, or -o; `conduct` and `sim
    /// serve` read NAME.servos.toml beside NAME.xml/NAME.urdf; the simulator locks the joints
    /// without a servo). Check it against the real robot's wiring before torque goes on.
    Servos {
        /// A bundled name or an MJCF or URDF file.
        robot: String,
        /// A servo on every joint, not only the arms' and the head's.
        #[arg(long)]
        all: bool,
        /// The servo model on every joint.
        #[arg(long, default_value = "XM430-W210")]
        servo: String,
        /// Write the map here instead of printing it.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
}

/// `conductor mel`.
#[derive(Debug, Args)]
pub struct MelArgs {
    /// Audio file: wav, flac, mp3 or ogg/vorbis, any sample rate and channel count.
    pub audio: PathBuf,
    /// Output .npy file.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// `conductor generate`.
#[derive(Debug, Args)]
#[command(after_long_help = "\
NOISE
  The generator takes one 8-d standard-normal vector per second of music. Without --noise, they
  are drawn from a ChaCha8 generator seeded with --seed (a random seed, printed, if none is given),
  one per started second of the whole piece, so the same seed gives the same motion.

LONG PIECES
  The network is run on 60 s windows that overlap by 10 s; in each overlap the earlier window
  fades out as the later fades in (raised cosine), so there is no seam. Every window uses the
  noise of the seconds it covers. A piece that does not end on a whole second is extended by
  mirroring its last frames and the extra output is cut off: every 3 mel frames give one
  keypoint frame.")]
pub struct GenerateArgs {
    /// Audio file (omit with --mel).
    #[arg(required_unless_present = "mel", conflicts_with = "mel")]
    pub audio: Option<PathBuf>,
    /// Precomputed mel features, (T90, 128) or (1, T90, 128) .npy, instead of an audio file.
    #[arg(long)]
    pub mel: Option<PathBuf>,
    /// Noise, (S, 8) or (1, S, 8) .npy with at least one vector per started second.
    #[arg(long, conflicts_with = "seed")]
    pub noise: Option<PathBuf>,
    /// Seed of the noise generator.
    #[arg(long)]
    pub seed: Option<u64>,
    /// ONNX generator model; default: the bundled model (trained by the project, see
    /// models/README.md). `conductor-train import-official` makes one of the official weights.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// `beats`: the right hand's strokes moved onto the music's beats, tracked over the whole
    /// piece from its features; `none`: the network's own timing.
    #[arg(long, value_enum, default_value = "beats")]
    pub sync: conductor_host::runtime::config::SyncMode,
    /// The beat tracker's activations.
    #[command(flatten)]
    pub tracker: TrackerChoice,
    /// Output .npy file.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// What the beat trackers of `generate` and `beats` follow (`conduct` takes the same flags as
/// overrides of its configuration's `[sync]`).
#[derive(Debug, Args)]
pub struct TrackerChoice {
    /// What the tracker follows: the bundled beat network's activations (the default; trained,
    /// see models/README.md) or the onset function.
    #[arg(long, value_enum, default_value = "network")]
    pub tracker: conductor_host::runtime::config::BeatTracker,
    /// The beat network the tracker follows (ONNX, as `conductor-train export-beats` writes
    /// it) instead of the bundled ones; only with the network's tracker. One that hears past
    /// each beat (`train-beats --lookahead-frames`) serves the offline tracker, and the bundled
    /// causal network `--online` and `--mic`.
    #[arg(long)]
    pub beat_network: Option<PathBuf>,
    /// The slowest tempo the tracker considers, beats per minute (theirs: 40).
    #[arg(long)]
    pub min_bpm: Option<f64>,
    /// The fastest tempo the tracker considers, beats per minute (theirs: 180 on the network,
    /// 220 on onsets): below a piece's running subdivisions, so that they are not taken for
    /// its beat.
    #[arg(long)]
    pub max_bpm: Option<f64>,
}

impl TrackerChoice {
    /// The trackers chosen, over the tempo range chosen.
    pub fn load(&self) -> anyhow::Result<conductor_host::beats::Tracker> {
        let evidence = self.tracker.evidence();
        let range = conductor_models::beats::TempoRange::for_evidence_within(
            evidence,
            self.min_bpm,
            self.max_bpm,
        )
        .map_err(|e| anyhow::anyhow!("--min-bpm / --max-bpm: {e}"))?;
        Ok(conductor_host::beats::Tracker::load(
            evidence,
            self.beat_network.as_deref(),
            range,
        )?)
    }
}

/// `conductor beats`.
#[derive(Debug, Args)]
pub struct BeatsArgs {
    /// Audio file (wav, flac, mp3, ogg/vorbis).
    #[arg(required_unless_present = "mic", conflicts_with = "mic")]
    pub audio: Option<PathBuf>,
    /// Listen to a microphone instead (the causal tracker, each beat printed as it is heard):
    /// the default input, or the one named (`conductor devices`); until Ctrl-C or --duration.
    #[arg(long, num_args = 0..=1)]
    pub mic: Option<Option<String>>,
    /// With --mic: stop after this many seconds.
    #[arg(long, requires = "mic")]
    pub duration: Option<f64>,
    /// The causal tracker, frame by frame as the music is heard (what the live path uses),
    /// instead of the offline pass over the whole piece.
    #[arg(long)]
    pub online: bool,
    /// The tracker's activations.
    #[command(flatten)]
    pub tracker: TrackerChoice,
    /// Write the beats as JSON (beats, downbeats, beats_in_bar, tempo_curve, confidence).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

/// `conductor bench`.
#[derive(Debug, Args)]
// One benchmark at a time (exit 2 for two); --pieces only for those that take pieces.
#[command(group(clap::ArgGroup::new("mode").args(["servos", "ik", "sim", "listen", "conduct", "beats"])))]
#[command(group(clap::ArgGroup::new("piece_benches").args(["conduct", "beats"])))]
pub struct BenchArgs {
    /// ONNX generator model; without it only the features are measured.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Python interpreter with librosa 0.11 and onnxruntime (see host/bench/requirements.txt).
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// Timed runs per side (after one warm-up).
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Measure the servo control cycle (10 servos, sync write + sync read) against its wire
    /// time instead, through the driver and the simulator's servos on a pseudo-terminal.
    #[arg(long)]
    pub servos: bool,
    /// Measure inverse kinematics against ikpy (see host/bench/requirements.txt) on the same
    /// chain and targets, and the retargeting throughput, instead.
    #[arg(long)]
    pub ik: bool,
    /// Measure the simulator (simulated seconds per wall second of the default robot at 1 kHz)
    /// against MuJoCo stepping the same MJCF, instead (`pip install mujoco==3.17.0`).
    #[arg(long)]
    pub sim: bool,
    /// Measure the live pipeline (per-frame inference, latency) on 20 s of music played in
    /// real time, instead (with --model, or the bundled streaming model).
    #[arg(long)]
    pub listen: bool,
    /// Conduct pieces with known beats on the simulator, instead: the latency budget stage by
    /// stage and the robot's ictus-to-beat offset (the bundled demo, or --pieces).
    #[arg(long)]
    pub conduct: bool,
    /// Track the beats of pieces with known beats, instead: conductor's causal and offline
    /// trackers beside aubio's causal and librosa's offline one, all scored by mir_eval (pip
    /// `aubio librosa mir_eval`), and the causal tracker's CPU time (the bundled demo, or
    /// --pieces).
    #[arg(long)]
    pub beats: bool,
    /// With --conduct: each piece conducted again with this fault scenario (TOML, as `conductor
    /// sim serve --faults`), its control cycles and beat alignment beside the clean run's.
    #[arg(long, requires = "conduct")]
    pub faults: Option<PathBuf>,
    /// With --conduct: each piece conducted again through the live path (played in real time
    /// as a microphone would hear it, the strokes locked live to the predicted beats), its beat
    /// alignment beside the file path's.
    #[arg(long, requires = "conduct")]
    pub live: bool,
    /// With --conduct: the configuration (TOML, as `conductor conduct --config`; its model,
    /// robot, sync and safety settings) instead of the defaults, to compare settings or models.
    #[arg(long, requires = "conduct")]
    pub config: Option<PathBuf>,
    /// With --conduct or --beats: a folder of pieces (NAME.wav + NAME.beats.json, or folders
    /// with audio.wav and beats.json, as `conductor-train synth-dataset` writes its test split).
    #[arg(long, requires = "piece_benches")]
    pub pieces: Option<PathBuf>,
    /// With --beats or --conduct: the beat network to measure (ONNX, as `conductor-train
    /// export-beats` writes it) instead of the bundled ones (with --conduct, it replaces the
    /// configuration's `sync.beat_network`). One that hears past each beat is measured
    /// offline, beside the bundled causal network online.
    #[arg(long, requires = "piece_benches")]
    pub beat_network: Option<PathBuf>,
    /// With --conduct: the slowest tempo the trackers consider, beats per minute (replaces
    /// the configuration's `sync.min_bpm`).
    #[arg(long, requires = "conduct")]
    pub min_bpm: Option<f64>,
    /// With --conduct: the fastest tempo the trackers consider, beats per minute (replaces
    /// the configuration's `sync.max_bpm`).
    #[arg(long, requires = "conduct")]
    pub max_bpm: Option<f64>,
}

/// `conductor servos`.
#[derive(Debug, Args)]
pub struct ServosArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: ServosCommand,
}

/// The robot's servos on a port.
#[derive(Debug, Args)]
pub struct RobotArgs {
    /// Serial port of the bus, e.g. /dev/ttyUSB0 (see `conductor servos ports`).
    #[arg(long)]
    pub port: PathBuf,
    /// The robot: a bundled name (conductor, conductor-3dof, robotis-op3), a servo map (.toml: IDs, models,
    /// offsets, directions, joint limits), or an MJCF/URDF file with NAME.servos.toml beside it.
    #[arg(long, default_value = "conductor")]
    pub robot: String,
    /// Baud rate [default: the map's].
    #[arg(long)]
    pub baud: Option<u32>,
}

/// Torque on or off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TorqueState {
    /// Hold the present pose (the goal is set to it first, so nothing jumps).
    On,
    /// Let go.
    Off,
}

/// The `conductor servos` subcommands.
#[derive(Debug, Subcommand)]
pub enum ServosCommand {
    /// List serial ports, known Dynamixel USB adapters (U2D2, USB2DYNAMIXEL) first.
    Ports,
    /// Find every servo on a port: a broadcast ping at each baud rate.
    Scan {
        /// Serial port, e.g. /dev/ttyUSB0.
        #[arg(long)]
        port: PathBuf,
        /// Baud rates to try, comma-separated [default: all that the servos support].
        #[arg(long, value_delimiter = ',')]
        baud: Vec<u32>,
    },
    /// Per-joint state of a robot's servos: position, speed, current, voltage, temperature, errors.
    Info(RobotArgs),
    /// Move one joint to one angle through the safety limiter (others hold), then let go.
    Move {
        /// The robot.
        #[command(flatten)]
        robot: RobotArgs,
        /// The joint's name in the servo map.
        #[arg(long)]
        joint: String,
        /// Target angle, degrees; a target beyond the joint's range stops at its end.
        #[arg(long, allow_hyphen_values = true)]
        angle_deg: f32,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 10.0)]
        timeout_s: f32,
        /// Leave the torque on at the end (it is switched off otherwise, and on Ctrl-C).
        #[arg(long)]
        keep_torque: bool,
    },
    /// Switch the torque of every servo on (holding the present pose) or off.
    Torque {
        /// The robot.
        #[command(flatten)]
        robot: RobotArgs,
        /// On or off.
        state: TorqueState,
    },
    /// Write each joint's range into its servo's Min/Max Position Limit (EEPROM; torque goes off).
    WriteLimits(RobotArgs),
    /// Set each servo's Return Delay Time, the wait before it answers (EEPROM; torque goes off).
    /// The factory's 500 µs is 5 ms of every 10 ms control cycle with ten servos.
    ReturnDelay {
        /// The robot.
        #[command(flatten)]
        robot: RobotArgs,
        /// The delay, µs (0–508, in steps of 2).
        #[arg(long, default_value_t = 0)]
        us: u32,
    },
    /// Reboot a joint's servo, clearing its hardware error (its torque comes back off).
    Reboot {
        /// The robot.
        #[command(flatten)]
        robot: RobotArgs,
        /// The joint's name in the servo map.
        #[arg(long)]
        joint: String,
    },
}
