//! The training stages on a tiny rendered dataset: they run, a resumed run draws and learns
//! exactly what the uninterrupted one does, the trained generator and beat network export to
//! ONNX that tract runs like burn, and the evaluations report their metrics.
#![cfg(feature = "train")]

use std::path::Path;

use burn::module::Module;
use burn::tensor::{Device, Distribution, Tensor};

use conductor_models::MelExtractor;
use conductor_models::dataset::Split;
use conductor_models::evaluate::{Judges, OnnxGenerator, evaluate};
use conductor_models::generator::onnx;
use conductor_models::synthetic::{Renderer, SyntheticPlan, write_synthetic_piece};
use conductor_models::train::{
    BEAT_NETWORK_FILE, BEST_BEAT_NETWORK_FILE, BEST_GENERATOR_FILE, BeatConfig, BeatStep,
    GanConfig, M2SNET_FILE, M2SNetConfig, M2SNetStep, Negatives, RunDir, train_beat_network,
    train_gan, train_m2snet,
};

/// burn's random draws are seeded per process: tests that check seeded runs take turns.
static SEEDED: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Two 20 s training pieces and one test piece, rendered; `None` (said) without a SoundFont.
fn tiny_dataset(root: &Path) -> Option<()> {
    let renderer = match Renderer::open(None) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("SKIPPED the training tests: {e} (CI installs timgm6mb-soundfont)");
            return None;
        }
    };
    let plan = SyntheticPlan {
        splits: vec![("train".into(), 2), ("test".into(), 1)],
        seconds: 20.0,
        seed: 4,
        audio_splits: vec![],
    };
    let mut extractor = MelExtractor::new();
    for (split, count) in &plan.splits {
        for i in 0..*count {
            write_synthetic_piece(root, split, i, &plan, &renderer, &mut extractor).unwrap();
        }
    }
    Some(())
}

fn m2snet_config(data: &Path, steps: usize) -> M2SNetConfig {
    M2SNetConfig {
        data: vec![data.to_path_buf()],
        split: "train".into(),
        steps,
        batch: 2,
        window_s: 20,
        clip_s: 5,
        learning_rate: 1e-3,
        negatives: Negatives::Hard,
        seed: 9,
        checkpoint_every: 1,
        augment: true,
    }
}

fn run_m2snet(dir: &Path, config: &M2SNetConfig, resume: bool) -> Vec<M2SNetStep> {
    let (run, state) = RunDir::open(dir, config, resume).unwrap();
    let mut steps = Vec::new();
    train_m2snet(config, &run, state.map(|s| s.step), &mut |s| {
        steps.push(s.clone())
    })
    .unwrap();
    steps
}

#[test]
fn both_stages_train_resume_export_and_evaluate() {
    let _turn = SEEDED.lock().unwrap_or_else(|e| e.into_inner());
    let root = tempfile::tempdir().unwrap();
    let data = root.path().join("data");
    if tiny_dataset(&data).is_none() {
        return;
    }

    // M²S-Net: three steps at once, and two then one more.
    let whole = run_m2snet(&root.path().join("whole"), &m2snet_config(&data, 3), false);
    assert_eq!(whole.len(), 3);
    assert_eq!(
        whole[0].negatives,
        Negatives::Easy,
        "the first epoch is easy"
    );
    assert!(
        whole
            .iter()
            .all(|s| s.losses.loss.is_finite() && (0.0..=1.0).contains(&s.losses.accuracy))
    );
    let split_dir = root.path().join("split");
    run_m2snet(&split_dir, &m2snet_config(&data, 2), false);
    let rest = run_m2snet(&split_dir, &m2snet_config(&data, 3), true);
    assert_eq!(rest.len(), 1);
    assert_eq!(rest[0].step, 3);
    assert!(
        (rest[0].losses.loss - whole[2].losses.loss).abs() < 1e-5,
        "resumed {} vs uninterrupted {}",
        rest[0].losses.loss,
        whole[2].losses.loss
    );
    let log = std::fs::read_to_string(split_dir.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 3);

    // M²S-GAN on the trained encoders.
    let gan = GanConfig {
        data: vec![data.clone()],
        split: "train".into(),
        m2snet: root.path().join("whole").join(M2SNET_FILE),
        steps: 2,
        batch: 2,
        window_s: 10,
        stride_s: 5,
        critic_iterations: 2,
        learning_rate: 5e-4,
        adversarial_weight: 1.0,
        sync_weight: 0.05,
        penalty_weight: 10.0,
        seed: 2,
        checkpoint_every: 10,
        lookahead_frames: None,
        augment: true,
        eval_split: "test".into(),
        eval_every: 2,
        eval_window_s: 10,
    };
    let (run, _) = RunDir::open(&root.path().join("gan"), &gan, false).unwrap();
    let mut records = Vec::new();
    let (generator, critic) =
        train_gan(&gan, &run, None, &mut |s| records.push(s.clone())).unwrap();
    assert_eq!(records.len(), 2);
    for r in records.iter().map(|r| r.losses) {
        // The critic's loss is −W + λ·penalty of the same update (WGAN-GP), the dataset's
        // conductor moves, and the generator's motion is not frozen.
        let expected = -r.w_distance + gan.penalty_weight as f32 * r.penalty;
        assert!(
            (r.critic_loss - expected).abs() <= 1e-3 * (1.0 + r.critic_loss.abs()),
            "{r:?}"
        );
        assert!(r.penalty >= 0.0 && r.sync >= 0.0, "{r:?}");
        assert!(r.sd_real > 0.005 && r.sd_generated > 0.0, "{r:?}");
    }
    assert!(run.file("generator.bpk").is_file() && run.file("critic.bpk").is_file());
    // Held out at step 2 only: the test piece conducted whole, its beat F a fraction, and the
    // best generator kept.
    assert!(records[0].held_out.is_none());
    let held_out = records[1].held_out.expect("evaluated at step 2");
    assert_eq!(held_out.pieces, 1);
    assert!(
        (0.0..=1.0).contains(&held_out.beat_f) && held_out.sdp > 0.0,
        "{held_out:?}"
    );
    assert!(run.file(BEST_GENERATOR_FILE).is_file());
    // One step, then the second resumed from the checkpoint, equals two at once.
    let one = GanConfig {
        steps: 1,
        checkpoint_every: 1,
        ..gan.clone()
    };
    let split_gan = root.path().join("gan-split");
    let (run_one, _) = RunDir::open(&split_gan, &one, false).unwrap();
    train_gan(&one, &run_one, None, &mut |_| {}).unwrap();
    let two = GanConfig {
        checkpoint_every: 1,
        ..gan.clone()
    };
    let (run_two, state) = RunDir::open(&split_gan, &two, true).unwrap();
    let mut resumed = Vec::new();
    train_gan(&two, &run_two, state.map(|s| s.step), &mut |s| {
        resumed.push(s.clone())
    })
    .unwrap();
    assert_eq!(resumed.len(), 1);
    let (a, b) = (resumed[0].losses, records[1].losses);
    assert!(
        (a.critic_loss - b.critic_loss).abs() < 1e-4 && (a.sync - b.sync).abs() < 1e-5,
        "resumed {a:?} vs uninterrupted {b:?}"
    );

    // Export: tract runs it like burn.
    let onnx_path = root.path().join("m2sgan.onnx");
    onnx::write_onnx(&generator, &onnx_path).unwrap();
    let device = Device::default();
    let mel = Tensor::<3>::random([1, 4 * 90, 128], Distribution::Uniform(0.0, 1.0), &device);
    let noise = Tensor::<3>::random([1, 4, 8], Distribution::Normal(0.0, 1.0), &device);
    let worst = onnx::max_difference_with_tract(&generator, &onnx_path, mel, noise).unwrap();
    assert!(worst < 1e-4, "burn and tract differ by {worst}");

    // Evaluation on the test piece, with the critic for W-dis.
    let split = Split::open(&data, "test").unwrap();
    let judges = Judges {
        sync: None,
        critic: Some(&critic),
    };
    let report = evaluate(&generator, &split, 10, 1, &judges, &device).unwrap();
    assert_eq!((report.pieces, report.windows), (1, 2));
    let m = report.metrics;
    assert!(m.mse.is_finite() && m.rde.is_finite() && m.sce.is_finite());
    assert!(report.w_dis.is_some_and(f64::is_finite) && report.se.is_none());
    let truth = report.truth_beat_alignment.as_ref().unwrap();
    assert!(
        truth.f_measure > 0.9,
        "the dataset's own conductor: {truth:?}"
    );
    // The exported file, run by tract, measures as the module does (same noise seed).
    let exported = OnnxGenerator::open(&onnx_path, 10).unwrap();
    let again = evaluate(&exported, &split, 10, 1, &judges, &device).unwrap();
    assert_eq!(again.windows, report.windows);
    let (a, b) = (again.metrics, report.metrics);
    assert!(
        (a.mse - b.mse).abs() <= 1e-4 * b.mse && (a.sd - b.sd).abs() <= 1e-4 * b.sd,
        "tract {a:?} vs burn {b:?}"
    );
    // Keypoints within float rounding find the same strokes (one stroke more or less on the
    // 20 s piece's ~30 beats would move F by ~0.03).
    let f = |r: &conductor_models::evaluate::EvaluationReport| {
        r.beat_alignment.as_ref().map_or(-1.0, |x| x.f_measure)
    };
    assert!(
        (f(&again) - f(&report)).abs() < 0.02,
        "{} vs {}",
        f(&again),
        f(&report)
    );
    let wrong = OnnxGenerator::open(&onnx_path, 30).unwrap();
    let error = evaluate(&wrong, &split, 10, 1, &judges, &device).unwrap_err();
    assert!(error.to_string().contains("30 s windows"), "{error}");
    let error = OnnxGenerator::open(&root.path().join("none.onnx"), 10)
        .err()
        .unwrap();
    assert!(error.to_string().contains("none.onnx"), "{error}");
}

fn beat_config(data: &Path, steps: usize) -> BeatConfig {
    BeatConfig {
        data: vec![data.to_path_buf()],
        split: "train".into(),
        eval_split: "test".into(),
        steps,
        batch: 2,
        window_s: 8.0,
        learning_rate: 2e-3,
        seed: 3,
        checkpoint_every: 1,
        eval_every: 3,
        init: None,
        no_beat_share: 0.0,
        channels: 32,
        lookahead_frames: 0,
    }
}

fn run_beats(dir: &Path, config: &BeatConfig, resume: bool) -> Vec<BeatStep> {
    let (run, state) = RunDir::open(dir, config, resume).unwrap();
    let mut steps = Vec::new();
    train_beat_network(config, &run, state.map(|s| s.step), &mut |s| {
        steps.push(s.clone())
    })
    .unwrap();
    steps
}

#[test]
fn the_beat_network_learns_resumes_keeps_its_best_and_exports() {
    let _turn = SEEDED.lock().unwrap_or_else(|e| e.into_inner());
    let root = tempfile::tempdir().unwrap();
    let data = root.path().join("data");
    if tiny_dataset(&data).is_none() {
        return;
    }
    let whole = run_beats(&root.path().join("whole"), &beat_config(&data, 6), false);
    assert_eq!(whole.len(), 6);
    // From the initial weights (a cross-entropy near 1 on two outputs) to the beats' base rate.
    assert!(
        whole[5].loss < 0.6 * whole[0].loss,
        "losses {:?}",
        whole.iter().map(|s| s.loss).collect::<Vec<_>>()
    );
    // Held out on steps 3 and 6 only, with F-measures that are fractions.
    let evaluated: Vec<usize> = whole
        .iter()
        .filter_map(|s| s.held_out.map(|_| s.step))
        .collect();
    assert_eq!(evaluated, [3, 6]);
    for h in whole.iter().filter_map(|s| s.held_out) {
        assert!((0.0..=1.0).contains(&h.online_f) && (0.0..=1.0).contains(&h.offline_f));
        assert!(h.loss.is_finite() && h.loss > 0.0);
    }

    // Four steps, then two more: the same draws and the same losses.
    let split_dir = root.path().join("split");
    run_beats(&split_dir, &beat_config(&data, 4), false);
    let rest = run_beats(&split_dir, &beat_config(&data, 6), true);
    assert_eq!(rest.iter().map(|s| s.step).collect::<Vec<_>>(), [5, 6]);
    for (resumed, uninterrupted) in rest.iter().zip(&whole[4..]) {
        assert!(
            (resumed.loss - uninterrupted.loss).abs() < 1e-5,
            "step {}: resumed {} vs uninterrupted {}",
            resumed.step,
            resumed.loss,
            uninterrupted.loss
        );
    }
    assert!(split_dir.join(BEST_BEAT_NETWORK_FILE).is_file());

    // A new run from the trained weights (`--init`) starts where they are, not from random
    // ones: its first step (the same draw as the first run's first) is near the trained loss.
    let init = BeatConfig {
        init: Some(split_dir.join(BEAT_NETWORK_FILE)),
        ..beat_config(&data, 1)
    };
    let warm = run_beats(&root.path().join("warm"), &init, false);
    assert!(
        warm[0].loss < 0.7 * whole[0].loss,
        "from the trained weights {} vs from random ones {}",
        warm[0].loss,
        whole[0].loss
    );
    // Widened to 48 channels (`--channels 48`), it starts there too, and its checkpoints are
    // of the wide network; a width the project does not load is refused.
    let wide = BeatConfig {
        channels: 48,
        ..init.clone()
    };
    let wide_steps = run_beats(&root.path().join("wide"), &wide, false);
    assert!(
        wide_steps[0].loss < 0.7 * whole[0].loss,
        "widened from the trained weights {} vs from random ones {}",
        wide_steps[0].loss,
        whole[0].loss
    );
    let saved = conductor_models::beat_network::BeatNetwork::load_file(
        &root.path().join("wide").join(BEAT_NETWORK_FILE),
        false,
        &Device::default(),
    )
    .unwrap();
    assert_eq!(saved.channels(), 48);
    let odd = BeatConfig {
        channels: 20,
        ..init.clone()
    };
    let (run, _) = RunDir::open(&root.path().join("odd"), &odd, false).unwrap();
    let error = train_beat_network(&odd, &run, None, &mut |_| {}).unwrap_err();
    assert!(error.to_string().contains("20 channels"), "{error}");
    let missing = BeatConfig {
        init: Some(root.path().join("none.bpk")),
        ..beat_config(&data, 1)
    };
    let (run, _) = RunDir::open(&root.path().join("missing"), &missing, false).unwrap();
    let error = train_beat_network(&missing, &run, None, &mut |_| {}).unwrap_err();
    assert!(error.to_string().contains("none.bpk"), "{error}");

    // Half the windows with no beat: the run trains and measures the trackers in held-out
    // sound with no beat; a share of every window is refused by name.
    let quiet = BeatConfig {
        no_beat_share: 0.5,
        ..beat_config(&data, 3)
    };
    let steps = run_beats(&root.path().join("quiet"), &quiet, false);
    let held_out = steps[2].held_out.expect("evaluated on step 3");
    assert!(
        held_out.no_beat_beats_per_min.is_finite() && held_out.no_beat_beats_per_min >= 0.0,
        "{held_out:?}"
    );
    let every = BeatConfig {
        no_beat_share: 1.0,
        ..beat_config(&data, 1)
    };
    let (run, _) = RunDir::open(&root.path().join("every"), &every, false).unwrap();
    let error = train_beat_network(&every, &run, None, &mut |_| {}).unwrap_err();
    assert!(error.to_string().contains("no beat"), "{error}");

    // The exported network runs in tract as in burn.
    let net = conductor_models::beat_network::BeatNetwork::new(&Device::default())
        .try_load_file(root.path().join("whole").join(BEST_BEAT_NETWORK_FILE))
        .unwrap();
    let path = root.path().join("beats.onnx");
    conductor_models::beat_network::onnx::write_onnx(&net, 0, &path).unwrap();
    let piece = Split::open(&data, "test").unwrap().piece(0).unwrap();
    let worst = conductor_models::beat_network::onnx::max_difference_with_tract(
        &net,
        &path,
        piece.mel.as_flat(),
    )
    .unwrap();
    assert!(worst < 1e-5, "burn and tract differ by {worst}");
}
