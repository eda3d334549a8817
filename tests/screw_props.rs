//! Property tests of the screw algebra (seed Eq. 3–7).

use assur::spatial::screw::{self, Pose, Screw};
use nalgebra::{Rotation3, Translation3, Unit, Vector3};
use proptest::prelude::*;

fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn unit() -> impl Strategy<Value = Unit<Vector3<f64>>> {
    vec3(1.0)
        .prop_filter("non-zero", |v| v.norm() > 0.1)
        .prop_map(Unit::new_normalize)
}

fn pose() -> impl Strategy<Value = Pose> {
    (vec3(2.0), vec3(3.0))
        .prop_map(|(t, r)| Pose::from_parts(Translation3::from(t), Rotation3::from_scaled_axis(r)))
}

fn screw6(r: f64) -> impl Strategy<Value = Screw> {
    (vec3(r), vec3(r)).prop_map(|(a, b)| screw::stack(&a, &b))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn adjoint_is_a_homomorphism(a in pose(), b in pose()) {
        let lhs = screw::adjoint(&(a * b));
        let rhs = screw::adjoint(&a) * screw::adjoint(&b);
        prop_assert!((lhs - rhs).abs().max() < 1e-12);
    }

    #[test]
    fn adjoint_matrix_equals_transform_twist(a in pose(), s in screw6(2.0)) {
        prop_assert!((screw::adjoint(&a) * s - screw::transform_twist(&a, &s)).abs().max() < 1e-12);
    }

    #[test]
    fn reciprocal_product_is_frame_invariant(a in pose(), w in screw6(2.0), t in screw6(2.0)) {
        let before = screw::reciprocal_product(&w, &t);
        let after = screw::reciprocal_product(&screw::transform_wrench(&a, &w), &screw::transform_twist(&a, &t));
        prop_assert!((before - after).abs() < 1e-11);
    }

    #[test]
    fn exp_log_round_trip(t in vec3(2.0), axis in unit(), angle in -3.1f64..3.1) {
        let p = Pose::from_parts(Translation3::from(t), Rotation3::from_axis_angle(&axis, angle));
        let back = screw::exp(&screw::log(&p));
        prop_assert!((back.to_homogeneous() - p.to_homogeneous()).abs().max() < 1e-10);
    }

    #[test]
    fn log_exp_round_trip(w in vec3(1.7), v in vec3(2.0)) {
        // |ω| < π so the logarithm returns the same twist.
        let xi = screw::stack(&w, &v);
        prop_assert!((screw::log(&screw::exp(&xi)) - xi).abs().max() < 1e-10);
    }

    #[test]
    fn revolute_displacement_is_rotation_about_the_axis(axis in unit(), s0 in vec3(1.0), theta in -6.0f64..6.0, x in vec3(1.0)) {
        let d = screw::joint_displacement(&screw::revolute(&axis, &s0), theta);
        // Direct: rotate x − s0 about the axis, add s0 back.
        let direct = Rotation3::from_axis_angle(&axis, theta) * (x - s0) + s0;
        let ours = (d * nalgebra::Point3::from(x)).coords;
        prop_assert!((ours - direct).norm() < 1e-12);
        let eq3 = screw::displacement(&axis, &s0, theta, 0.0);
        prop_assert!((eq3.to_homogeneous() - d.to_homogeneous()).abs().max() < 1e-12);
    }

    #[test]
    fn prismatic_displacement_is_translation(axis in unit(), t in -2.0f64..2.0, x in vec3(1.0)) {
        let d = screw::joint_displacement(&screw::prismatic(&axis), t);
        let ours = (d * nalgebra::Point3::from(x)).coords;
        prop_assert!((ours - (x + axis.into_inner() * t)).norm() < 1e-12);
        prop_assert!((d.rotation.matrix() - nalgebra::Matrix3::identity()).abs().max() < 1e-15);
    }

    #[test]
    fn exp_of_joint_screw_equals_eq3(axis in unit(), s0 in vec3(1.0), theta in -3.0f64..3.0) {
        let general = screw::exp(&(screw::revolute(&axis, &s0) * theta));
        let eq3 = screw::displacement(&axis, &s0, theta, 0.0);
        prop_assert!((general.to_homogeneous() - eq3.to_homogeneous()).abs().max() < 1e-12);
    }

    #[test]
    fn pose_error_vanishes_at_target_and_points_to_it(a in pose(), d in vec3(0.1)) {
        prop_assert!(screw::pose_error(&a, &a).norm() < 1e-12);
        let moved = Pose::from_parts(Translation3::from(a.translation.vector + d), a.rotation);
        let e = screw::pose_error(&a, &moved);
        prop_assert!((screw::linear(&e) - d).norm() < 1e-12);
    }
}
