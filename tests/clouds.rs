//! Point-cloud obstacles (issue 26): the shipped cloud scene against its primitive twin, the
//! public API's updates and refusals, and cloud distances through `Distances` against the
//! primitive the cloud samples.

mod common;

use assur::Method;
use assur::io::scene;
use assur::sim::{self, RunStatus};
use common::cloud::{binary_ply, box_surface};
use common::crate_path;

/// The shipped `scenes/clouds/p6r_box.ply`: p6r_box's box (0.20 × 0.10 × 0.40 m), a 1 cm
/// grid over its faces, 3 mm of noise.
fn p6r_box_cloud() -> Vec<[f64; 3]> {
    box_surface([0.20, 0.10, 0.40], 0.01, 0.003, 26)
}

/// The shipped file is what the generator writes (`ASSUR_WRITE_CLOUDS=1` rewrites it).
#[test]
fn the_shipped_box_cloud_is_the_generators() {
    let path = crate_path("scenes/clouds/p6r_box.ply");
    let bytes = binary_ply(&p6r_box_cloud());
    if std::env::var_os("ASSUR_WRITE_CLOUDS").is_some() {
        std::fs::write(&path, &bytes).unwrap();
    }
    assert!(
        std::fs::read(&path).unwrap() == bytes,
        "{} differs from the generator",
        path.display()
    );
    let read = assur::world::read_points(&path).unwrap();
    assert_eq!(read.len(), p6r_box_cloud().len());
}

/// The box seen as a cloud: the pseudo-inverse baseline drives the elbow into the inflated
/// points; the default method keeps the safety distance and tracks, as it does for the box.
#[test]
fn the_cloud_scene_keeps_the_safety_distance_like_the_box_scene() {
    for file in ["scenes/p6r_box.toml", "scenes/p6r_box_cloud.toml"] {
        let mut s = scene::load(crate_path(file)).unwrap();
        assert_eq!(s.params.method, Method::Annihilator);
        let ann = sim::run(&s, None).unwrap();
        s.params.method = Method::Pseudoinverse;
        let pinv = sim::run(&s, None).unwrap();
        assert_eq!(
            pinv.status,
            RunStatus::Collision,
            "{file}: the baseline must cross"
        );
        let floor = s.params.avoidance.safety_distance - s.clearance_tolerance;
        let kept = ann.min_clearance.unwrap();
        assert!(kept >= floor, "{file}: clearance {kept}");
        assert_eq!(ann.status, RunStatus::Completed, "{file}");
        assert!(
            ann.max_position_error <= 1e-4,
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
