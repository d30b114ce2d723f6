//! Retargeting allocates nothing per frame once warm: the solver, the Jacobians and the forward
//! kinematics keep their buffers (a counting global allocator, counting this thread only).

#![allow(unsafe_code)] // A global allocator is an unsafe trait; this one only forwards and counts.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use conductor_kinematics::retarget::{Method, Retargeter};
use firmware_shared::KeypointFrame;
use firmware_shared::safety::JointLimits;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: every call is forwarded to the system allocator unchanged; the counter only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract is passed on.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// A conductor beating: the right wrist swings down and up, the left arm mirrors it softly.
fn frame(t: f64) -> KeypointFrame {
    let swing = (std::f64::consts::TAU * 1.5 * t).sin() as f32;
    let points: [[f32; 2]; 13] = [
        [0.5, 0.30],
        [0.52, 0.28],
        [0.48, 0.28],
        [0.55, 0.29],
        [0.45, 0.29],
        [0.62, 0.42],
        [0.38, 0.42],
        [0.70, 0.52 + 0.03 * swing],
        [0.30, 0.50 + 0.08 * swing],
        [0.72, 0.40 + 0.05 * swing],
        [0.22, 0.36 + 0.15 * swing],
        [0.57, 0.75],
        [0.43, 0.75],
    ];
    let flat: Vec<f32> = points.iter().flatten().copied().collect();
    KeypointFrame::from_flat(&flat).expect("13 points")
}

#[test]
fn retargeting_a_frame_allocates_nothing_once_warm() {
    let robots = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/robots");
    let frames: Vec<KeypointFrame> = (0..300).map(|k| frame(k as f64 / 30.0)).collect();
    for file in ["conductor.xml", "conductor-3dof.xml", "robotis-op3.xml"] {
        let model = conductor_kinematics::load(&robots.join(file)).expect("loads");
        for method in Method::ALL {
            let mut retargeter = Retargeter::new(model.clone(), method).expect("maps itself");
            let mut q = vec![0.0; model.dof()];
            for f in &frames[..10] {
                retargeter.retarget(f, &mut q);
            }
            ALLOCATIONS.store(0, Ordering::Relaxed);
            COUNTING.with(|c| c.set(true));
            for f in &frames[10..] {
                retargeter.retarget(f, &mut q);
                retargeter.arm_points(&q);
            }
            COUNTING.with(|c| c.set(false));
            let count = ALLOCATIONS.load(Ordering::Relaxed);
            assert_eq!(
                count,
                0,
                "{file}, {}: {count} allocations in 290 frames",
                method.name()
            );
            assert!(q.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn retargeting_within_motion_bounds_allocates_nothing_once_warm() {
    let robots = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/robots");
    // Fast strokes against slow joints: every frame is bounded and its arms solved again.
    let frames: Vec<KeypointFrame> = (0..300).map(|k| frame(k as f64 / 30.0)).collect();
    for file in ["conductor.xml", "robotis-op3.xml"] {
        let model = conductor_kinematics::load(&robots.join(file)).expect("loads");
        let limits = model
            .hinges
            .iter()
            .map(|h| {
                h.range_rad.map(|(low, high)| JointLimits {
                    min_rad: low as f32,
                    max_rad: high as f32,
                    max_velocity_rad_s: 0.5,
                    max_acceleration_rad_s2: 5.0,
                })
            })
            .collect();
        let mut retargeter = Retargeter::new(model.clone(), Method::BoneDirection).expect("maps");
        retargeter.bound_motion(limits);
        let mut q = vec![0.0; model.dof()];
        for f in &frames[..10] {
            retargeter.retarget_within(f, 0.01, &mut q);
        }
        ALLOCATIONS.store(0, Ordering::Relaxed);
        COUNTING.with(|c| c.set(true));
        let mut bounded = 0;
        for f in &frames[10..] {
            bounded += usize::from(retargeter.retarget_within(f, 0.01, &mut q).bounded_joints > 0);
        }
        COUNTING.with(|c| c.set(false));
        let count = ALLOCATIONS.load(Ordering::Relaxed);
        assert_eq!(count, 0, "{file}: {count} allocations in 290 frames");
        assert!(bounded > 200, "{file}: bounded in {bounded} frames");
    }
}
