//! Reference IK timings for `conductor bench --ik`: the `k` crate on the same chain and targets.
//!
//! ```text
//! k-reference URDF TARGETS.npy INITIAL.npy
//! ```
//!
//! TARGETS is (N, 3) wrist positions (m), INITIAL (N, 3) warm starts of the right arm's three
//! joints (rad), both little-endian f32 as `conductor` writes them. Prints
//! `{"best_s": mean per solve, "median_s": median solve, "runs": 1, "success": fraction}`:
//! a solve succeeds when `k`'s own forward kinematics puts the wrist within 1 mm of the target,
//! the criterion the other two sides use.

use std::time::Instant;

use k::nalgebra::{Isometry3, Translation3, UnitQuaternion};
use k::{Constraints, InverseKinematicsSolver, JacobianIkSolver, SerialChain};

/// A solve succeeds within this distance, m.
const SUCCESS_M: f64 = 1e-3;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(json) => println!("{json}"),
        Err(e) => {
            eprintln!("k-reference: {e}");
            std::process::exit(1);
        }
    }
}

fn run(args: &[String]) -> Result<String, String> {
    let [urdf, targets, initial] = args else {
        return Err("usage: k-reference URDF TARGETS.npy INITIAL.npy".into());
    };
    let tree = k::Chain::<f64>::from_urdf_file(urdf).map_err(|e| format!("{urdf}: {e}"))?;
    let wrist = tree
        .find_link("right_wrist")
        .ok_or_else(|| format!("{urdf}: no right_wrist link"))?;
    let arm = SerialChain::from_end(wrist);
    let (target_shape, targets) = read_f32_npy(targets)?;
    let (initial_shape, initial) = read_f32_npy(initial)?;
    let dof = arm.dof();
    if target_shape.get(1) != Some(&3) || initial_shape.get(1) != Some(&dof) {
        return Err(format!(
            "expected (N, 3) targets and (N, {dof}) starts, got {target_shape:?} and {initial_shape:?}"
        ));
    }
    // Position only: the 3-joint arm cannot hold an orientation as well.
    let constraints = Constraints {
        rotation_x: false,
        rotation_y: false,
        rotation_z: false,
        ..Constraints::default()
    };
    // k's defaults stop at 1 mm after at most 10 steps; ask for 0.1 mm in up to 100 steps so
    // that a reported failure is the solver's, not the stopping rule's.
    let solver = JacobianIkSolver::new(1e-4, 1e-2, 0.5, 100);
    let mut times = Vec::with_capacity(target_shape[0]);
    let mut successes = 0usize;
    for (target, start) in targets.chunks(3).zip(initial.chunks(dof)) {
        let start: Vec<f64> = start.iter().map(|&v| f64::from(v)).collect();
        arm.set_joint_positions_clamped(&start);
        let goal = Translation3::new(
            f64::from(target[0]),
            f64::from(target[1]),
            f64::from(target[2]),
        );
        let pose = Isometry3::from_parts(goal, UnitQuaternion::identity());
        let t = Instant::now();
        // A failure to converge is counted below by distance, like the other sides do.
        let _ = solver.solve_with_constraints(&arm, &pose, &constraints);
        times.push(t.elapsed().as_secs_f64());
        let reached = arm.end_transform().translation.vector;
        if (reached - goal.vector).norm() < SUCCESS_M {
            successes += 1;
        }
    }
    if times.is_empty() {
        return Err("no targets".into());
    }
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    Ok(format!(
        "{{\"best_s\": {mean:e}, \"median_s\": {median:e}, \"runs\": 1, \"success\": {}}}",
        successes as f64 / targets.len().div_euclid(3) as f64
    ))
}

/// Reads a little-endian f32 .npy in C order (what `conductor_models::npy` writes).
fn read_f32_npy(path: &str) -> Result<(Vec<usize>, Vec<f32>), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let bad = |why: &str| format!("{path}: {why}");
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy file"));
    }
    let (header_len, header_start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        _ => return Err(bad("unsupported .npy version")),
    };
    let header = bytes
        .get(header_start..header_start + header_len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| bad("truncated header"))?;
    if !header.contains("'<f4'") || header.contains("'fortran_order': True") {
        return Err(bad("expected little-endian f32 in C order"));
    }
    let shape_text = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad("no shape in the header"))?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| bad("bad shape")))
        .collect::<Result<_, _>>()?;
    let data = &bytes[header_start + header_len..];
    let count: usize = shape.iter().product();
    if data.len() != count * 4 {
        return Err(bad("data length does not match the shape"));
    }
    let values = data
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    Ok((shape, values))
}
