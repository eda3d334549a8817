//! Point-cloud obstacles (issue 26): the shipped cloud scene against its primitive twin, the
//! public API's updates and refusals, and cloud distances through `Distances` against the
//! primitive the cloud samples.

mod common;

use assur::sim::RunStatus;
use common::cloud::{ball_surface, binary_ply, box_surface};
use common::crate_path;

/// The shipped `scenes/clouds/p6r_box.ply`: p6r_box's box (0.20 × 0.10 × 0.40 m), a 1 cm
/// grid over its faces, 3 mm of noise.
fn p6r_box_cloud() -> Vec<[f64; 3]> {
    box_surface([0.20, 0.10, 0.40], 0.01, 0.003, 26)
}

/// The shipped `scenes/clouds/ball_8cm.ply`: p6r_falling_ball's ball (radius 0.08 m) as 5000
/// points, 1 mm noise.
fn ball_8cm_cloud() -> Vec<[f64; 3]> {
    ball_surface([0.0; 3], 0.08, 5000, 0.001, 24)
}

/// The shipped files are what the generator writes (`ASSUR_WRITE_CLOUDS=1` rewrites them).
#[test]
fn the_shipped_clouds_are_the_generators() {
    for (file, points) in [
        ("scenes/clouds/p6r_box.ply", p6r_box_cloud()),
        ("scenes/clouds/ball_8cm.ply", ball_8cm_cloud()),
    ] {
        let path = crate_path(file);
        let bytes = binary_ply(&points);
        if std::env::var_os("ASSUR_WRITE_CLOUDS").is_some() {
            std::fs::write(&path, &bytes).unwrap();
        }
        assert!(
            std::fs::read(&path).unwrap() == bytes,
            "{file} differs from the generator"
        );
        assert_eq!(assur::world::read_points(&path).unwrap().len(), points.len());
    }
}

/// Each scene of `files` (a primitive and its cloud twin): the pseudo-inverse baseline goes
/// inside the obstacle; the default keeps the safety distance (less the clearance tolerance),
/// completes, and holds the tip within `tracking` (m).
fn kept_out_like_the_twin(files: [&str; 2], tracking: f64) {
    for file in files {
        let (s, ann, pinv) = common::default_and_baseline(file);
        assert_eq!(pinv.status, RunStatus::Collision, "{file}: the baseline must hit");
        let floor = s.params.avoidance.safety_distance - s.clearance_tolerance;
        let kept = ann.min_clearance.unwrap();
        assert!(kept >= floor, "{file}: clearance {kept}");
        assert_eq!(ann.status, RunStatus::Completed, "{file}");
        assert!(
            ann.max_position_error <= tracking,
            "{file}: {:e}",
            ann.max_position_error
        );
        eprintln!(
            "{file}: default clearance {kept:.4} m, position error {:.1e} m; baseline {:.4} m",
            ann.max_position_error,
            pinv.min_clearance.unwrap()
        );
    }
}

/// A moving cloud (the falling ball's surface, scripted like the ball): the baseline lets it
/// into the elbow; the default keeps the safety distance and the pose, with the look-ahead
/// escape acting, as for the ball.
#[test]
fn a_falling_cloud_is_kept_out_like_the_falling_ball() {
    kept_out_like_the_twin(
        ["scenes/p6r_falling_ball.toml", "scenes/p6r_falling_cloud.toml"],
        1e-3,
    );
}

/// The box seen as a cloud: the pseudo-inverse baseline drives the elbow into the inflated
/// points; the default method keeps the safety distance and tracks, as it does for the box.
#[test]
fn the_cloud_scene_keeps_the_safety_distance_like_the_box_scene() {
    kept_out_like_the_twin(["scenes/p6r_box.toml", "scenes/p6r_box_cloud.toml"], 1e-4);
}

/// Writes `files` (name, bytes) and a copy of `scenes/p6r_box_cloud.toml` pointing at
/// `cloud` into a fresh folder; returns the scene's path.
fn cloud_scene(case: &str, cloud: &str, files: &[(&str, &[u8])]) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("assur-clouds-{}-{case}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
    let text = std::fs::read_to_string(crate_path("scenes/p6r_box_cloud.toml"))
        .unwrap()
        .replace("../urdf/", &format!("{}/urdf/", env!("CARGO_MANIFEST_DIR")))
        .replace("clouds/p6r_box.ply", cloud);
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// A bad-file case: its name, the cloud path the scene names, the files written, and what the
/// error must say.
type Case<'a> = (&'a str, &'a str, Vec<(&'a str, &'a [u8])>, Vec<&'a str>);

/// A cloud file that is empty, truncated, holds a NaN, lacks a coordinate or is missing:
/// `assur run` exits 2 with one line naming the scene key, the file and the element or line.
#[test]
fn bad_cloud_files_are_refused_by_name() {
    let ply = binary_ply(&p6r_box_cloud());
    let truncated = &ply[..ply.len() - 7];
    let count = p6r_box_cloud().len();
    let cut = format!("expected {count}, got {}", count - 1);
    let cases: [Case<'_>; 6] = [
        (
            "empty",
            "empty.xyz",
            vec![("empty.xyz", b"# no points\n")],
            vec!["empty.xyz", "no points"],
        ),
        (
            "truncated",
            "cut.ply",
            vec![("cut.ply", truncated)],
            vec!["cut.ply", "element `vertex`", &cut],
        ),
        (
            "nan",
            "nan.xyz",
            vec![("nan.xyz", b"0 0 0\n0.1 nan 0.2\n")],
            vec!["box_cloud", "point 1 is not finite"],
        ),
        (
            "short",
            "short.xyz",
            vec![("short.xyz", b"0 0 0\n\n0.1 0.2\n")],
            vec!["short.xyz", "line 3"],
        ),
        ("missing", "nowhere.ply", vec![], vec!["nowhere.ply"]),
        (
            "format",
            "cloud.pcd",
            vec![("cloud.pcd", b"")],
            vec!["unsupported point-cloud format `pcd`"],
        ),
    ];
    for (case, cloud, files, needles) in cases {
        let path = cloud_scene(case, cloud, &files);
        let out = common::assur(&["run", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{case}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{case}: {err}");
        assert!(err.contains("obstacles[0].shape"), "{case}: {err}");
        for n in &needles {
            assert!(err.contains(n), "{case}: `{n}` not in {err}");
        }
    }
}

/// The public API refuses bad clouds by the obstacle's name, and `set_points` on another
/// shape; a refused update leaves the cloud as it was.
#[test]
fn bad_points_through_the_api_are_refused_by_name() {
    use assur::spatial::screw::Pose;
    use assur::world::{Geometry, Obstacle};
    use nalgebra::Point3;
    let p = |x: f64| Point3::new(x, 0.0, 0.0);
    let err = |r: Result<Obstacle, assur::world::GeometryError>| r.unwrap_err().to_string();
    let none: &[Point3<f64>] = &[];
    assert!(
        err(Obstacle::points("cam", none, 0.01, Pose::identity()))
            .contains("`cam`: the point cloud is empty")
    );
    let e = err(Obstacle::points(
        "cam",
        &[p(0.0), p(f64::NAN)],
        0.01,
        Pose::identity(),
    ));
    assert!(e.contains("`cam`") && e.contains("point 1 is not finite"), "{e}");
    let e = err(Obstacle::points_with_capacity(
        "cam",
        &[p(0.0), p(1.0)],
        0.01,
        1,
        Pose::identity(),
    ));
    assert!(e.contains("2 points exceed the cloud's capacity of 1"), "{e}");
    assert!(err(Obstacle::points("cam", &[p(0.0)], -0.01, Pose::identity())).contains("point radius"));
    let mut cam =
        Obstacle::points_with_capacity("cam", &[p(0.0), p(1.0)], 0.01, 4, Pose::identity()).unwrap();
    assert!(
        cam.set_points(&[p(0.0); 5])
            .unwrap_err()
            .to_string()
            .contains("capacity of 4")
    );
    assert!(cam.set_points(&[p(2.0), p(f64::INFINITY)]).is_err());
    assert!(cam.set_points(none).is_err());
    assert_eq!(cam.cloud().unwrap().len(), 2);
    cam.set_points(&[p(3.0); 4]).unwrap();
    assert_eq!(cam.cloud().unwrap().len(), 4);
    let mut ball = Obstacle::new("ball", Geometry::Sphere { radius: 0.1 }, Pose::identity()).unwrap();
    let e = ball.set_points(&[p(0.0)]).unwrap_err().to_string();
    assert!(e.contains("`ball` is not a point cloud"), "{e}");
}
