//! The mel features against the official ones (`NAME.mel.npy`, made by librosa and OpenCV).

use conductor_host::audio::load_for_features;
use conductor_models::MelExtractor;
use conductor_models::npy;
use conductor_tests::{max_abs_diff, reference_dir, reference_pieces};

#[test]
fn mel_matches_the_official_features_within_1e_4() {
    let Some(dir) = reference_dir("mel_matches_the_official_features_within_1e_4") else {
        return;
    };
    let pieces = reference_pieces(&dir);
    assert!(
        !pieces.is_empty(),
        "no reference pieces in {}",
        dir.display()
    );
    let mut extractor = MelExtractor::new();
    for name in pieces {
        let outputs = dir.join("outputs");
        let samples = load_for_features(&outputs.join(format!("{name}.wav")))
            .expect("reference audio decodes");
        let ours = extractor.extract(&samples).expect("features");
        let path = outputs.join(format!("{name}.mel.npy"));
        let reference = npy::read_f32(&path)
            .expect("reference mel")
            .expect_shape(&path, &[None, Some(128)])
            .expect("(T, 128)");
        assert_eq!(
            ours.frames() as u64,
            reference.shape[0],
            "{name}: frame count"
        );
        // Every frame is compared; the whole file is within tolerance, edges included.
        let worst = max_abs_diff(ours.as_flat(), &reference.values);
        eprintln!("{name}: {} frames, max |Δ| = {worst:.2e}", ours.frames());
        assert!(worst <= 1e-4, "{name}: max |Δ| = {worst}");
    }
}
