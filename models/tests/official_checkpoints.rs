//! The official checkpoints in burn: the generator against the official outputs, the ONNX export
//! against burn, and the M²S-Net on the official motion.
#![cfg(feature = "train")]

use std::path::{Path, PathBuf};

use burn::tensor::{Device, Distribution, Tensor, TensorData};

use conductor_models::checkpoint::ImportError;
use conductor_models::generator::{self, onnx};
use conductor_models::{m2snet, npy};

fn reference_dir(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("CONDUCTOR_REFERENCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/virtualconductor")
        });
    if dir.join("M2SGAN_official_pretrained.pt").is_file() {
        Some(dir)
    } else if std::env::var("CI").is_ok_and(|v| v == "true") {
        // CI always has it: there its absence is a failure, not a skip.
        panic!(
            "{test}: no official reference data at {} and CI=true",
            dir.display()
        );
    } else {
        eprintln!(
            "SKIPPED {test}: no official reference data at {} (CI has it)",
            dir.display()
        );
        None
    }
}

fn tensor3(values: Vec<f32>, shape: [usize; 3], device: &Device) -> Tensor<3> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

#[test]
fn official_weights_reproduce_the_official_motion_within_1e_4() {
    let Some(dir) = reference_dir("official_weights_reproduce_the_official_motion_within_1e_4")
    else {
        return;
    };
    let device = Device::default();
    let generator = generator::load_official(&dir.join("M2SGAN_official_pretrained.pt"), &device)
        .expect("import");
    for name in ["bach_bwv66_6", "beethoven_op18no1_m1"] {
        let out = dir.join("outputs");
        let noise = npy::read_f32(&out.join(format!("{name}.noise.npy"))).expect("noise");
        let seconds = noise.shape[1] as usize;
        let mel = npy::read_f32(&out.join(format!("{name}.mel.npy"))).expect("mel");
        let mel_values = mel.values[..seconds * 90 * 128].to_vec();
        let expected = npy::read_f32(&out.join(format!("{name}.motion.npy"))).expect("motion");
        assert_eq!(expected.shape, vec![seconds as u64 * 30, 13, 2]);

        let motion = generator.forward(
            tensor3(mel_values, [1, seconds * 90, 128], &device),
            tensor3(noise.values, [1, seconds, 8], &device),
        );
        assert_eq!(motion.dims(), [1, seconds * 30, 13, 2]);
        let got = motion.into_data().try_to_vec::<f32>().expect("f32");
        let worst = got
            .iter()
            .zip(&expected.values)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        eprintln!("{name}: {seconds} s, max |Δ| = {worst:.2e}");
        assert!(worst <= 1e-4, "{name}: max |Δ| = {worst}");
    }
}

#[test]
fn the_onnx_export_runs_in_tract_like_burn() {
    let Some(dir) = reference_dir("the_onnx_export_runs_in_tract_like_burn") else {
        return;
    };
    let device = Device::default();
    let generator = generator::load_official(&dir.join("M2SGAN_official_pretrained.pt"), &device)
        .expect("import");
    let tmp = tempfile::tempdir().expect("temp dir");
    let path = tmp.path().join("g.onnx");
    onnx::write_onnx(&generator, &path).expect("export");
    for seconds in [3, 7] {
        let mel = Tensor::<3>::random(
            [1, seconds * 90, 128],
            Distribution::Uniform(0.0, 1.0),
            &device,
        );
        let noise = Tensor::<3>::random([1, seconds, 8], Distribution::Normal(0.0, 1.0), &device);
        let worst = onnx::max_difference_with_tract(&generator, &path, mel, noise)
            .expect("tract runs the export");
        assert!(
            worst <= 1e-5,
            "{seconds} s: burn and tract differ by {worst}"
        );
    }
}

#[test]
fn a_freshly_initialised_generator_exports_too() {
    // No reference data needed: the export must not depend on the official weights.
    let device = Device::default();
    let generator = generator::Generator::new(&device);
    let tmp = tempfile::tempdir().expect("temp dir");
    let path = tmp.path().join("fresh.onnx");
    onnx::write_onnx(&generator, &path).expect("export");
    let mel = Tensor::<3>::random([1, 4 * 90, 128], Distribution::Uniform(0.0, 1.0), &device);
    let noise = Tensor::<3>::random([1, 4, 8], Distribution::Normal(0.0, 1.0), &device);
    let worst = onnx::max_difference_with_tract(&generator, &path, mel, noise)
        .expect("tract runs the export");
    assert!(worst <= 1e-5, "burn and tract differ by {worst}");
}

#[test]
fn wrong_checkpoints_are_clear_errors() {
    let device = Device::default();
    let tmp = tempfile::tempdir().expect("temp dir");
    let missing = tmp.path().join("nope.pt");
    let err = generator::load_official(&missing, &device).expect_err("missing file");
    assert!(
        matches!(err, ImportError::Io { .. }) && err.to_string().contains("nope.pt"),
        "{err}"
    );

    let garbage = tmp.path().join("garbage.pt");
    std::fs::write(&garbage, vec![7u8; 4096]).expect("write");
    let err = generator::load_official(&garbage, &device).expect_err("garbage");
    assert!(
        matches!(err, ImportError::Unreadable { .. }) && err.to_string().contains("garbage.pt"),
        "{err}"
    );

    let Some(dir) = reference_dir("wrong_checkpoints_are_clear_errors (M²S-Net part)") else {
        return;
    };
    let err = generator::load_official(&dir.join("M2SNet_official_pretrained.pt"), &device)
        .expect_err("M²S-Net");
    assert!(matches!(err, ImportError::WrongNetwork { .. }), "{err}");
    assert!(err.to_string().contains("M²S-Net"), "{err}");
}

/// The official M²S-Net's mean sync probability of 10 s windows of `mel` with `motion` late by
/// `shift` frames (30 Hz).
fn sync_probability(net: &m2snet::M2SNet, mel: &[f32], motion: &[f32], shift: usize) -> f32 {
    let device = Device::default();
    let seconds = mel.len() / (90 * 128);
    let mut probabilities = Vec::new();
    let mut start = 0;
    while (start + 10) * 30 + shift <= seconds * 30 {
        let m = &mel[start * 90 * 128..(start + 10) * 90 * 128];
        let y = &motion[(start * 30 + shift) * 26..((start + 10) * 30 + shift) * 26];
        let m = tensor3(m.to_vec(), [1, 900, 128], &device);
        let y = Tensor::<4>::from_data(TensorData::new(y.to_vec(), [1, 300, 13, 2]), &device);
        let p: f32 = net.forward(m, y).mean().into_scalar();
        probabilities.push(p);
        start += 10;
    }
    assert!(!probabilities.is_empty());
    probabilities.iter().sum::<f32>() / probabilities.len() as f32
}

#[test]
fn the_official_m2snet_finds_the_official_motion_in_sync() {
    let Some(dir) = reference_dir("the_official_m2snet_finds_the_official_motion_in_sync") else {
        return;
    };
    let device = Device::default();
    let net = m2snet::load_official(&dir.join("M2SNet_official_pretrained.pt"), &device)
        .expect("the official M²S-Net loads");
    for name in ["bach_bwv66_6", "beethoven_op18no1_m1"] {
        let outputs = dir.join("outputs");
        let mel = npy::read_f32(&outputs.join(format!("{name}.mel.npy")))
            .expect("mel")
            .values;
        let motion = npy::read_f32(&outputs.join(format!("{name}.motion.npy")))
            .expect("motion")
            .values;
        let mel = &mel[..motion.len() / 26 * 3 * 128];
        let in_sync = sync_probability(&net, mel, motion.as_slice(), 0);
        // Super-hard negatives: the same motion, a fraction of a beat late.
        assert!(in_sync > 0.5, "{name}: in-sync probability {in_sync}");
        for shift in [9, 12] {
            let late = sync_probability(&net, mel, motion.as_slice(), shift);
            eprintln!("{name}: in sync {in_sync:.3}, {shift} frames late {late:.3}");
            assert!(
                in_sync > late + 0.1,
                "{name}: {in_sync} vs {late} at {shift} frames"
            );
        }
    }
}

#[test]
fn each_loader_names_the_other_checkpoint() {
    let Some(dir) = reference_dir("each_loader_names_the_other_checkpoint") else {
        return;
    };
    let device = Device::default();
    let err = m2snet::load_official(&dir.join("M2SGAN_official_pretrained.pt"), &device)
        .expect_err("a generator is not an M²S-Net");
    let text = err.to_string();
    assert!(matches!(err, ImportError::WrongNetwork { .. }), "{text}");
    assert!(
        text.contains("not an M²S-Net") && text.contains("generator checkpoint"),
        "{text}"
    );
    m2snet::load_official(&dir.join("M2SNet_test_official_pretrained.pt"), &device)
        .expect("the test-split M²S-Net loads too");
}
