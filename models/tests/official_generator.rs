//! The burn generator with the official weights against the official outputs, and the ONNX
//! export against burn.
#![cfg(feature = "train")]

use std::path::{Path, PathBuf};

use burn::tensor::{Device, Distribution, Tensor, TensorData};

use conductor_models::generator::{self, ImportError, onnx};
use conductor_models::npy;

fn reference_dir(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("CONDUCTOR_REFERENCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/virtualconductor")
        });
    if dir.join("M2SGAN_official_pretrained.pt").is_file() {
        Some(dir)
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
    assert!(matches!(err, ImportError::NotAGenerator { .. }), "{err}");
    assert!(err.to_string().contains("M²S-Net"), "{err}");
}
