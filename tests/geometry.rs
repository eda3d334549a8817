//! Distances from parry against closed forms, and robot colliders against a plane.

mod common;

use assur::io::urdf::{self, LoadOptions};
use assur::spatial::screw::Pose;
use assur::world::{self, Geometry, MeshMode, Obstacle, RobotGeometry};
use common::{Rng, crate_path};
use nalgebra::{Rotation3, Translation3, Unit, Vector3};

fn pose(t: Vector3<f64>, r: Vector3<f64>) -> Pose {
    Pose::from_parts(Translation3::from(t), Rotation3::from_scaled_axis(r))
}

fn random_pose(rng: &mut Rng, spread: f64) -> Pose {
    let v = |rng: &mut Rng, s: f64| Vector3::new(rng.uniform(-s, s), rng.uniform(-s, s), rng.uniform(-s, s));
    pose(v(rng, spread), v(rng, 3.0))
}

#[test]
fn sphere_plane_distance_is_the_closed_form() {
    let mut rng = Rng::new(1);
    for _ in 0..500 {
        let plane_pose = random_pose(&mut rng, 1.0);
        let plane = Obstacle::new("plane", Geometry::Plane, plane_pose).unwrap();
        let r = rng.uniform(0.01, 0.5);
        let c = Vector3::new(
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
        );
        let sphere = Obstacle::new("s", Geometry::Sphere { radius: r }, pose(c, Vector3::zeros())).unwrap();
        let n = plane_pose.rotation * Vector3::z();
        let expected = n.dot(&(c - plane_pose.translation.vector)) - r;
        let d = world::shape_distance(&plane, &sphere).unwrap();
        assert!((d - expected).abs() < 1e-9, "{d} vs {expected}");
    }
}

#[test]
fn box_plane_distance_is_the_closed_form() {
    let mut rng = Rng::new(2);
    for _ in 0..500 {
        let plane_pose = random_pose(&mut rng, 1.0);
        let plane = Obstacle::new("plane", Geometry::Plane, plane_pose).unwrap();
        let size = [
            rng.uniform(0.05, 0.6),
            rng.uniform(0.05, 0.6),
            rng.uniform(0.05, 0.6),
        ];
        let bp = random_pose(&mut rng, 2.0);
        let boxed = Obstacle::new(
            "b",
            Geometry::Box {
                size: Vector3::from(size),
            },
            bp,
        )
        .unwrap();
        // Lowest corner along the normal: centre height minus the support of the half-extents.
        let n = plane_pose.rotation * Vector3::z();
        let nl = bp.rotation.inverse() * n;
        let support = 0.5 * (size[0] * nl.x.abs() + size[1] * nl.y.abs() + size[2] * nl.z.abs());
        let expected = n.dot(&(bp.translation.vector - plane_pose.translation.vector)) - support;
        let d = world::shape_distance(&plane, &boxed).unwrap();
        assert!((d - expected).abs() < 1e-9, "{d} vs {expected}");
    }
}

#[test]
fn capsule_sphere_distance_is_the_closed_form() {
    let mut rng = Rng::new(3);
    for _ in 0..500 {
        let cp = random_pose(&mut rng, 1.0);
        let (rc, len) = (rng.uniform(0.02, 0.3), rng.uniform(0.1, 1.0));
        let capsule = Obstacle::new(
            "c",
            Geometry::Capsule {
                radius: rc,
                length: len,
            },
            cp,
        )
        .unwrap();
        let rs = rng.uniform(0.02, 0.3);
        let centre = Vector3::new(
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
        );
        let sphere = Obstacle::new(
            "s",
            Geometry::Sphere { radius: rs },
            pose(centre, Vector3::zeros()),
        )
        .unwrap();
        // Distance from the centre to the capsule's segment, minus both radii.
        let axis = cp.rotation * Vector3::z();
        let a = cp.translation.vector - axis * (len / 2.0);
        let t = (centre - a).dot(&axis).clamp(0.0, len);
        let expected = (centre - (a + axis * t)).norm() - rc - rs;
        if expected < -0.5 * rc.min(rs) {
            continue; // deep penetration: EPA depth, not this formula
        }
        let d = world::shape_distance(&capsule, &sphere).unwrap();
        assert!((d - expected).abs() < 1e-9, "{d} vs {expected}");
    }
}

#[test]
fn cylinder_obstacles_lie_along_their_z_axis() {
    let cyl = Obstacle::new(
        "c",
        Geometry::Cylinder {
            radius: 0.1,
            length: 1.0,
        },
        Pose::identity(),
    )
    .unwrap();
    let above = Obstacle::new(
        "s",
        Geometry::Sphere { radius: 0.1 },
        pose(Vector3::new(0.0, 0.0, 0.8), Vector3::zeros()),
    )
    .unwrap();
    assert!((world::shape_distance(&cyl, &above).unwrap() - 0.2).abs() < 1e-9);
    let side = Obstacle::new(
        "s",
        Geometry::Sphere { radius: 0.1 },
        pose(Vector3::new(0.5, 0.0, 0.0), Vector3::zeros()),
    )
    .unwrap();
    assert!((world::shape_distance(&cyl, &side).unwrap() - 0.3).abs() < 1e-9);
}

#[test]
fn p6r_link_distances_to_a_plane_have_witnesses_and_normals() {
    let robot = urdf::load(crate_path("urdf/p6r.urdf"), &LoadOptions::default()).unwrap();
    let geom = RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap();
    // Every link but the massless tool has colliders.
    assert_eq!(geom.links().len(), robot.links.len() - 1);
    let n = Unit::new_normalize(Vector3::new(0.2, -0.3, 1.0));
    let plane_pose = Pose::from_parts(
        Translation3::new(0.0, 0.0, -1.5),
        Rotation3::rotation_between(&Vector3::z(), &n).unwrap(),
    );
    let plane = Obstacle::new("floor", Geometry::Plane, plane_pose).unwrap();
    let k = robot.forward(&[0.0, 0.3, 0.8, -0.6, 0.1, 0.9, 0.0]).unwrap();
    let mut out = Vec::new();
    world::Distances::new(&geom, 1)
        .measure(&robot, &k, &geom, std::slice::from_ref(&plane), 10.0, &mut out)
        .unwrap();
    assert_eq!(out.len(), geom.links().len());
    for p in &out {
        assert!((p.normal - n.into_inner()).norm() < 1e-9);
        // The witness on the plane is on the plane; the gap along n is the distance.
        assert!(
            n.dot(&(p.point_on_obstacle - plane_pose.translation.vector))
                .abs()
                < 1e-9
        );
        assert!((n.dot(&(p.point_on_link - p.point_on_obstacle)) - p.distance).abs() < 1e-9);
    }
    assert!(out.iter().all(|p| p.distance > 0.5), "{out:?}");
    // A cutoff below every distance leaves nothing.
    world::Distances::new(&geom, 1)
        .measure(&robot, &k, &geom, std::slice::from_ref(&plane), 1e-3, &mut out)
        .unwrap();
    assert!(out.is_empty());
}

/// A mesh obstacle at the origin.
fn mesh_obstacle(
    path: std::path::PathBuf,
    scale: f64,
    mode: MeshMode,
) -> Result<Obstacle, world::GeometryError> {
    let g = Geometry::Mesh {
        uri: String::new(),
        path: Some(path),
        scale: Vector3::repeat(scale),
        mode: Some(mode),
    };
    Obstacle::new("mesh", g, Pose::identity())
}

#[test]
fn stl_meshes_load_as_hulls_and_trimeshes() {
    let path = crate_path("tests/fixtures/demo_pkg/meshes/tetra.stl");
    for mode in [MeshMode::ConvexHull, MeshMode::TriMesh] {
        let m = mesh_obstacle(path.clone(), 1.0, mode).unwrap();
        let s = Obstacle::new(
            "s",
            Geometry::Sphere { radius: 0.05 },
            pose(Vector3::new(0.0, 0.0, -0.3), Vector3::zeros()),
        )
        .unwrap();
        // The tetrahedron's face z = 0 is closest: distance 0.3 − 0.05.
        let d = world::shape_distance(&m, &s).unwrap();
        assert!((d - 0.25).abs() < 1e-9, "{mode:?}: {d}");
    }
    let missing = mesh_obstacle("nope.stl".into(), 1.0, MeshMode::ConvexHull);
    assert!(matches!(missing, Err(world::GeometryError::BadMesh { .. })));
}

#[test]
fn obj_and_collada_meshes_load_like_stl() {
    for file in ["tetra.obj", "tetra.dae", "tetra.stl"] {
        let path = crate_path(&format!("tests/fixtures/demo_pkg/meshes/{file}"));
        for mode in [MeshMode::ConvexHull, MeshMode::TriMesh] {
            let m = mesh_obstacle(path.clone(), 2.0, mode).unwrap();
            // Scaled by 2: the slanted face x + y + z = 0.2; a sphere centred on the diagonal.
            let c = Vector3::new(0.3, 0.3, 0.3);
            let s = Obstacle::new("s", Geometry::Sphere { radius: 0.02 }, pose(c, Vector3::zeros())).unwrap();
            let expected = (c.sum() - 0.2) / 3f64.sqrt() - 0.02;
            let d = world::shape_distance(&m, &s).unwrap();
            // The mesh readers store coordinates as f32: 0.1 carries a 1.5e-9 rounding.
            assert!((d - expected).abs() < 1e-7, "{file} {mode:?}: {d} vs {expected}");
        }
    }
    let unsupported = world::load_mesh(std::path::Path::new("part.ply"), &Vector3::repeat(1.0));
    let e = unsupported.unwrap_err().to_string();
    assert!(
        e.contains("part.ply") && e.contains("unsupported mesh format `ply`"),
        "{e}"
    );
}

#[test]
fn a_missing_collision_mesh_is_an_error_where_geometry_is_needed() {
    let text = r#"<robot name="r"><link name="a"/><link name="b"><collision><geometry><mesh filename="package://nowhere/m.stl"/></geometry></collision></link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    // Loading the kinematics works (with a warning) ...
    let robot = urdf::load_str(text, None, &LoadOptions::default()).unwrap();
    assert!(
        robot
            .warnings
            .iter()
            .any(|w| w.contains("package://nowhere/m.stl"))
    );
    // ... building the colliders does not.
    match RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap_err() {
        world::GeometryError::MissingMesh { link, uri } => {
            assert_eq!((link.as_str(), uri.as_str()), ("b", "package://nowhere/m.stl"));
        }
        e => panic!("unexpected {e}"),
    }
}

/// example-robot-data's Panda, to its hand.
fn panda() -> assur::kinematics::Robot {
    urdf::load(
        crate_path("urdf/example-robot-data/robots/panda_description/urdf/panda.urdf"),
        &LoadOptions {
            tip: Some("panda_hand".into()),
            ..Default::default()
        },
    )
    .unwrap()
}

/// The bound of a far pair (`Distances::set_exact_within`) is a lower bound of the exact
/// distance, and every pair the bound could bring within `within` is measured exactly: the
/// Panda's mesh hulls and the P6R's primitives, among balls, boxes and capsules at random.
#[test]
fn far_pairs_get_a_lower_bound_and_near_ones_the_exact_distance() {
    let panda = panda();
    let p6r = urdf::load(crate_path("urdf/p6r.urdf"), &LoadOptions::default()).unwrap();
    let mut rng = Rng::new(31);
    let (mut bounds, mut exact_near) = (0, 0);
    for robot in [&panda, &p6r] {
        let geom = RobotGeometry::new(robot, MeshMode::ConvexHull).unwrap();
        for _ in 0..40 {
            let q: Vec<f64> = robot
                .joints
                .iter()
                .map(|j| rng.uniform(j.limits.lower.max(-2.5), j.limits.upper.min(2.5)))
                .collect();
            let k = robot.forward(&q).unwrap();
            let shape = match rng.uniform(0.0, 3.0) as u32 {
                0 => Geometry::Sphere {
                    radius: rng.uniform(0.02, 0.15),
                },
                1 => Geometry::Box {
                    size: Vector3::new(
                        rng.uniform(0.05, 0.4),
                        rng.uniform(0.05, 0.4),
                        rng.uniform(0.05, 0.4),
                    ),
                },
                _ => Geometry::Capsule {
                    radius: rng.uniform(0.02, 0.1),
                    length: rng.uniform(0.05, 0.4),
                },
            };
            let obstacle = Obstacle::new("o", shape, random_pose(&mut rng, 0.9)).unwrap();
            let obstacles = std::slice::from_ref(&obstacle);
            let (mut exact, mut bounded) = (Vec::new(), Vec::new());
            world::Distances::new(&geom, 1)
                .measure(robot, &k, &geom, obstacles, 3.0, &mut exact)
                .unwrap();
            let within = 0.24;
            let mut d = world::Distances::new(&geom, 1);
            d.set_exact_within(Some(within));
            d.measure(robot, &k, &geom, obstacles, 3.0, &mut bounded).unwrap();
            assert!(exact.iter().all(|p| p.exact));
            for b in &bounded {
                let e = exact
                    .iter()
                    .find(|e| e.link == b.link)
                    .unwrap_or_else(|| panic!("{:?} has no exact pair", b.link));
                if b.exact {
                    assert!((b.distance - e.distance).abs() < 1e-12, "{b:?} vs {e:?}");
                    exact_near += usize::from(e.distance < within);
                } else {
                    bounds += 1;
                    assert!(b.distance > within, "{b:?}");
                    assert!(
                        b.distance <= e.distance + 1e-12,
                        "bound {} above {}",
                        b.distance,
                        e.distance
                    );
                    // The witnesses and normal agree with the bound.
                    let gap = b.point_on_link - b.point_on_obstacle;
                    assert!(
                        (gap.norm() - b.distance).abs() < 1e-9 && (gap.normalize() - b.normal).norm() < 1e-9
                    );
                }
            }
            // Every link within `within` is there, exact.
            for e in exact.iter().filter(|e| e.distance < within) {
                let b = bounded.iter().find(|b| b.link == e.link).unwrap();
                assert!(b.exact, "{:?} at {} got a bound", e.link, e.distance);
            }
        }
    }
    assert!(
        bounds > 100 && exact_near > 20,
        "{bounds} bounds, {exact_near} exact pairs near"
    );
}

/// Two queries' distances agree to 1e-9 m and their witness points to 1e-6 m.
fn agree((da, pa): (f64, Vector3<f64>), (db, pb): (f64, Vector3<f64>), what: &str) {
    assert!((da - db).abs() < 1e-9 && (pa - pb).norm() < 1e-6, "{what}");
}

/// Warm-started queries (each pair's last simplex and direction, `Distances` and
/// `world::Warm` kept from tick to tick) give the cold queries' distances and witnesses along
/// a smooth motion: the Panda's hulls against a ball passing the arm, and its hull pairs.
#[test]
fn warm_started_distances_equal_cold_ones_along_a_motion() {
    let panda = panda();
    let geom = RobotGeometry::new(&panda, MeshMode::ConvexHull).unwrap();
    let n = geom.colliders.len();
    let pairs: Vec<(usize, usize)> = (0..n).flat_map(|a| (a + 2..n).map(move |b| (a, b))).collect();
    let mut warm = world::Distances::new(&geom, 1);
    let mut self_warm = vec![world::Warm::default(); pairs.len()];
    let q0 = [0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8];
    let (mut compared, mut self_compared) = (0, 0);
    for step in 0..400 {
        let t = step as f64 * 0.01;
        let q: Vec<f64> = q0
            .iter()
            .enumerate()
            .map(|(i, x)| x + 0.4 * (t * (0.7 + 0.1 * i as f64)).sin())
            .collect();
        let k = panda.forward(&q).unwrap();
        let ball = Obstacle::new(
            "ball",
            Geometry::Sphere { radius: 0.05 },
            pose(Vector3::new(0.5 - 0.2 * t, 0.1, 0.5), Vector3::zeros()),
        )
        .unwrap();
        let obstacles = std::slice::from_ref(&ball);
        let (mut ours, mut cold) = (Vec::new(), Vec::new());
        warm.measure(&panda, &k, &geom, obstacles, 0.3, &mut ours)
            .unwrap();
        let mut fresh = world::Distances::new(&geom, 1);
        fresh
            .measure(&panda, &k, &geom, obstacles, 0.3, &mut cold)
            .unwrap();
        assert_eq!(ours.len(), cold.len(), "step {step}");
        for (a, b) in ours.iter().zip(&cold) {
            assert_eq!(a.collider, b.collider);
            agree(
                (a.distance, a.point_on_link),
                (b.distance, b.point_on_link),
                &format!("step {step}: {a:?} vs {b:?}"),
            );
            compared += 1;
        }
        for (i, &pair) in pairs.iter().enumerate() {
            let ours = warm
                .self_contact(&panda, &geom, i, pair, 0.05, &mut self_warm[i])
                .unwrap();
            let cold = fresh
                .self_contact(&panda, &geom, i, pair, 0.05, &mut world::Warm::default())
                .unwrap();
            match (ours, cold) {
                (Some(a), Some(b)) => {
                    agree(
                        (a.distance, a.point_a),
                        (b.distance, b.point_a),
                        &format!("step {step}, pair {pair:?}: {a:?} vs {b:?}"),
                    );
                    self_compared += 1;
                }
                (None, None) => {}
                other => panic!("step {step}, pair {pair:?}: {other:?}"),
            }
        }
    }
    assert!(
        compared > 400 && self_compared > 400,
        "{compared} obstacle pairs, {self_compared} self pairs"
    );
}
