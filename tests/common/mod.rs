//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod cloud;
pub mod draw;
pub mod witness;

use std::path::{Path, PathBuf};

use assur::spatial::screw::Pose;
use nalgebra::{Rotation3, Translation3, Unit, Vector3};

/// Path of a file in the crate.
pub fn crate_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The scene `file` (crate path) run with its default method, asserted the annihilator, and
/// with the pseudo-inverse baseline: `(scene, default, baseline)`.
pub fn default_and_baseline(
    file: &str,
) -> (assur::io::scene::Scene, assur::sim::Summary, assur::sim::Summary) {
    let mut s = assur::io::scene::load(crate_path(file)).unwrap();
    assert_eq!(s.params.method, assur::Method::Annihilator, "{file}");
    let default = assur::sim::run(&s, None).unwrap();
    s.params.method = assur::Method::Pseudoinverse;
    let baseline = assur::sim::run(&s, None).unwrap();
    (s, default, baseline)
}

/// Runs the `assur` binary in the crate folder.
pub fn assur(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_assur"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs")
}

/// A small deterministic generator (SplitMix64) so tests need no extra crate.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Forward kinematics the URDF way, independent of assur's screws: walk the joints from the
/// base to `tip_link`, composing `origin · motion(q)` (rotation about / translation along the
/// local axis), straight from the urdf-rs structures.
pub fn urdf_chain_fk(urdf: &urdf_rs::Robot, tip_link: &str, q: &[f64]) -> Pose {
    let mut qi = 0;
    let pose = urdf_tree_fk(urdf, tip_link, |_| {
        qi += 1;
        q[qi - 1]
    });
    assert_eq!(qi, q.len(), "posture length");
    pose
}

/// As [`urdf_chain_fk`], with the value of every moving joint on the way given by `value`.
pub fn urdf_tree_fk(
    urdf: &urdf_rs::Robot,
    tip_link: &str,
    mut value: impl FnMut(&urdf_rs::Joint) -> f64,
) -> Pose {
    let mut joints = Vec::new();
    let mut at = tip_link.to_string();
    while let Some(j) = urdf.joints.iter().find(|j| j.child.link == at) {
        joints.push(j);
        at = j.parent.link.clone();
    }
    joints.reverse();
    let mut pose = Pose::identity();
    for j in joints {
        let o = &j.origin;
        let origin = Pose::from_parts(
            Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
            Rotation3::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
        );
        let axis = Unit::new_normalize(Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]));
        let motion = match j.joint_type {
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Pose::from_parts(
                Translation3::identity(),
                Rotation3::from_axis_angle(&axis, value(j)),
            ),
            urdf_rs::JointType::Prismatic => Pose::from_parts(
                Translation3::from(axis.into_inner() * value(j)),
                Rotation3::identity(),
            ),
            _ => Pose::identity(),
        };
        pose = pose * origin * motion;
    }
    pose
}

/// Largest entry-wise difference of two poses' homogeneous matrices.
pub fn pose_diff(a: &Pose, b: &Pose) -> f64 {
    (a.to_homogeneous() - b.to_homogeneous()).abs().max()
}

/// Random P6R dimensions over the ranges the closed-form tests sweep.
pub fn random_dims(rng: &mut Rng) -> assur::davies::p6r::Dims {
    assur::davies::p6r::Dims {
        a2: rng.uniform(0.2, 1.5),
        a3: rng.uniform(0.2, 1.5),
        a4: rng.uniform(0.05, 1.0),
        d4: rng.uniform(-0.3, 0.3),
    }
}

/// A random posture inside the joint limits (continuous joints in [−π, π]).
pub fn random_posture(robot: &assur::kinematics::Robot, rng: &mut Rng) -> Vec<f64> {
    robot
        .joints
        .iter()
        .map(|j| {
            let lo = j.limits.lower.max(-std::f64::consts::PI);
            let hi = j.limits.upper.min(std::f64::consts::PI);
            rng.uniform(lo, hi)
        })
        .collect()
}

/// The smallest clearance of a moving link to an obstacle at each step (`.0`), and the
/// smallest self-clearance (`.1`), as `(t, distance)`.
#[derive(Default)]
pub struct Clearances(pub Vec<(f64, f64)>, pub Vec<(f64, f64)>);

impl assur::sim::Observer for Clearances {
    fn step(&mut self, scene: &assur::sim::Scene, v: &assur::sim::StepView<'_>) {
        let d = v.report.nearest_moving(&scene.robot);
        self.0.push((v.t, d));
        let s = v
            .report
            .self_pairs
            .iter()
            .map(|p| p.distance)
            .fold(f64::INFINITY, f64::min);
        self.1.push((v.t, s));
    }
}
