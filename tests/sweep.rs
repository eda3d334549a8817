//! `assur sweep` and the `sweep` module: cells against `assur analyze --json`, the closed-form
//! curves against the numeric zeros, the CSV and PNG outputs, bad input.

mod common;

use assur::davies::p6r::{self, Family};
use assur::io::urdf;
use assur::kinematics::Robot;
use assur::sweep::curves::{self, factor};
use assur::sweep::{self, Axis, Evaluator, Spec, SweepError};
use common::{Rng, assur, crate_path};

const SEED_Q: &str = "0,0.3,1.2,-1.6,0.1,0.9,0";
const SEED_PLANE: &str = "1.5707963267948966,0.15";

fn p6r() -> Robot {
    urdf::load(crate_path("urdf/p6r.urdf"), &Default::default()).unwrap()
}

fn spec(
    robot: &Robot,
    joints: [usize; 2],
    ranges: [(f64, f64); 2],
    points: [usize; 2],
    plane: (f64, f64),
) -> Spec {
    Spec {
        q: vec![0.0, 0.3, 1.2, -1.6, 0.1, 0.9, 0.0],
        axes: [0, 1].map(|k| Axis {
            joint: joints[k],
            range: ranges[k],
            points: points[k],
        }),
        plane_angles: plane,
        attach: p6r::elbow(robot).unwrap(),
    }
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("assur-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// `assur sweep` of the shipped P6R at the seed's posture and plane, then `extra`.
fn seed_sweep<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "sweep",
        "urdf/p6r.urdf",
        "--q",
        SEED_Q,
        "--plane-angles",
        SEED_PLANE,
    ];
    v.extend_from_slice(extra);
    v
}

fn close(a: f64, b: f64, rel: f64, floor: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(floor)
}

#[test]
fn sampled_cells_equal_analyze_json() {
    let csv = tmp("cells.csv");
    let out = assur(&seed_sweep(&[
        "--joints",
        "j3,j4",
        "--range",
        "-2.5:2.7,-2:1.9",
        "--grid",
        "9x7",
        "--csv",
        csv.to_str().unwrap(),
    ]));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "j3,j4,det,sigma_min,s3,s6,f3,u_dot_y4,family"
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 9 * 7, "one row per cell");
    let mut seen = std::collections::BTreeSet::new();
    for (k, row) in rows.iter().enumerate().filter(|(k, _)| k % 4 == 0) {
        let v: Vec<f64> = row[..8].iter().map(|x| x.parse().unwrap()).collect();
        seen.insert(k);
        let q = format!("0,0.3,{},{},0.1,0.9,0", v[0], v[1]);
        let a = assur(&[
            "analyze",
            "urdf/p6r.urdf",
            "--q",
            &q,
            "--plane-angles",
            SEED_PLANE,
            "--json",
        ]);
        assert!(a.status.success());
        let j: serde_json::Value = serde_json::from_slice(&a.stdout).unwrap();
        let (det, smin) = (j["det"].as_f64().unwrap(), j["sigma_min"].as_f64().unwrap());
        assert!(close(v[2], det, 1e-9, 1e-12), "cell {k}: det {} vs {det}", v[2]);
        assert!(
            close(v[3], smin, 1e-9, 1e-12),
            "cell {k}: σ_min {} vs {smin}",
            v[3]
        );
        for (i, key) in ["s3", "s6", "f3", "u_dot_y4"].iter().enumerate() {
            let f = j["factors"][key].as_f64().unwrap();
            assert!(close(v[4 + i], f, 1e-12, 1e-12), "cell {k}: {key}");
        }
    }
    assert_eq!(seen.len(), 16);
    // The grid's first and last values are the range's ends.
    assert_eq!(rows[0][0], "-2.5");
    assert_eq!(rows.last().unwrap()[0], "2.7");
    assert_eq!(rows.last().unwrap()[1], "1.9");
}

#[test]
fn closed_form_curves_pass_through_the_numeric_zeros() {
    let robot = p6r();
    let dims = p6r::detect(&robot).unwrap();
    let mut rng = Rng::new(11);
    let mut traced = [0usize; 4];
    let mut worst: f64 = 0.0;
    let pairs = [[2, 3], [1, 5], [1, 3], [3, 2], [2, 5], [4, 5]];
    for (case, joints) in pairs.iter().enumerate() {
        let plane = (rng.uniform(-1.5, 1.6), rng.uniform(-1.4, 1.4));
        let limits = |j: usize| Axis::default_range(&robot, j);
        let s = spec(
            &robot,
            *joints,
            [limits(joints[0]), limits(joints[1])],
            [64, 48],
            plane,
        );
        let map = sweep::sweep(&robot, &s).unwrap();
        let scale = map.scale();
        assert!(scale > 0.0 && map.det.iter().chain(&map.sigma_min).all(|v| v.is_finite()));
        let mut ev = Evaluator::new(&robot, &s).unwrap();
        for c in curves::p6r_curves(&dims, &s) {
            assert!(!c.everywhere);
            traced[Family::ALL.iter().position(|f| *f == c.family).unwrap()] += c.segments.len();
            for seg in &c.segments {
                for (a, b) in seg {
                    let d = ev.at(*a, *b).unwrap().det;
                    worst = worst.max(d.abs() / scale);
                    assert!(
                        d.abs() <= 1e-9 * scale,
                        "case {case} {:?} at ({a}, {b}): |det| {d:e} vs scale {scale:e}",
                        c.family
                    );
                }
            }
        }
        // Conversely: wherever the numeric det changes sign between neighbouring cells, a
        // closed-form factor changes sign on the same grid edge.
        let [ax, bx] = s.axes;
        let factor_signs = |i: usize, j: usize| -> [bool; 4] {
            let mut q: [f64; 7] = std::array::from_fn(|k| s.q[k]);
            q[ax.joint] = ax.value(i);
            q[bx.joint] = bx.value(j);
            Family::ALL.map(|f| factor(&dims, f, &q, plane.0, plane.1) >= 0.0)
        };
        let det = |i: usize, j: usize| map.det[i * bx.points + j];
        for i in 0..ax.points {
            for j in 0..bx.points {
                for (i2, j2) in [(i + 1, j), (i, j + 1)] {
                    if i2 >= ax.points || j2 >= bx.points {
                        continue;
                    }
                    if (det(i, j) >= 0.0) != (det(i2, j2) >= 0.0) {
                        assert_ne!(
                            factor_signs(i, j),
                            factor_signs(i2, j2),
                            "case {case} edge ({i},{j})–({i2},{j2})"
                        );
                    }
                }
            }
        }
    }
    assert!(
        traced.iter().all(|&n| n > 0),
        "every family traced somewhere: {traced:?}"
    );
    eprintln!("curve pieces per family {traced:?}; worst |det| / scale at a curve point {worst:.2e}");
}

#[test]
fn a_factor_zero_at_the_held_posture_covers_the_whole_map() {
    let robot = p6r();
    let dims = p6r::detect(&robot).unwrap();
    let mut s = spec(&robot, [1, 3], [(-1.0, 1.0), (-1.0, 1.0)], [16, 16], (0.4, 0.2));
    s.q[5] = 0.0; // θ6 = 0: s6 vanishes whatever θ2 and θ4.
    let c = curves::p6r_curves(&dims, &s);
    assert!(c[1].everywhere && c[1].segments.is_empty());
    assert!(!c[0].everywhere && !c[2].everywhere);
    let map = sweep::sweep(&robot, &s).unwrap();
    assert!(map.sigma_min.iter().all(|v| *v < 1e-12), "every cell singular");
}

#[test]
fn the_map_is_the_same_with_and_without_threads() {
    let robot = p6r();
    let s = spec(&robot, [2, 3], [(-2.0, 2.0), (-1.5, 1.5)], [23, 17], (0.3, -0.2));
    let map = sweep::sweep(&robot, &s).unwrap();
    let mut ev = Evaluator::new(&robot, &s).unwrap();
    for i in 0..23 {
        for j in 0..17 {
            let m = ev.at(s.axes[0].value(i), s.axes[1].value(j)).unwrap();
            let c = i * 17 + j;
            assert!(close(map.det[c], m.det, 1e-12, 1e-12));
            assert!(close(map.sigma_min[c], m.sigma_min, 1e-10, 1e-9));
        }
    }
}

#[test]
fn the_png_decodes_with_the_expected_size() {
    let png_path = tmp("map.png");
    let out = assur(&seed_sweep(&[
        "--joints",
        "j2,j6",
        "--grid",
        "40x30",
        "--png",
        png_path.to_str().unwrap(),
        "--path",
        "scenes/p6r_plane.toml",
    ]));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("40 × 30 cells"), "{stdout}");
    assert!(stdout.contains("s6 = 0"), "{stdout}");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png_path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), assur::io::plot::SIZE);
    let pixels = &buf[..info.buffer_size()];
    let distinct: std::collections::BTreeSet<&[u8]> = pixels.chunks(3).collect();
    assert!(
        distinct.len() > 100,
        "a picture, not a blank: {} colours",
        distinct.len()
    );
}

#[test]
fn the_spec_is_refused_by_name() {
    let robot = p6r();
    let base = spec(&robot, [2, 3], [(-1.0, 1.0), (-1.0, 1.0)], [8, 8], (0.0, 0.0));
    let mut same = base.clone();
    same.axes[1].joint = 2;
    assert_eq!(same.validate(&robot), Err(SweepError::SameJoint("j3".into())));
    let mut wide = base.clone();
    wide.axes[0].range = (-3.0, 1.0);
    assert!(matches!(wide.validate(&robot), Err(SweepError::Range { joint, .. }) if joint == "j3"));
    for n in [0, 1, sweep::MAX_GRID + 1] {
        let mut g = base.clone();
        g.axes[1].points = n;
        assert_eq!(g.validate(&robot), Err(SweepError::Grid(n)));
    }
    let mut far = base.clone();
    far.axes[0].joint = 7;
    assert!(matches!(far.validate(&robot), Err(SweepError::Input(m)) if m.contains("joint index 7")));
    let mut nan = base.clone();
    nan.q[4] = f64::NAN;
    assert!(matches!(nan.validate(&robot), Err(SweepError::Input(_))));
    let six = urdf::load(
        crate_path("urdf/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"),
        &urdf::LoadOptions {
            tip: Some("tool0".into()),
            ..Default::default()
        },
    )
    .unwrap();
    let mut s = base.clone();
    s.q = vec![0.0; six.dof()];
    assert_eq!(s.validate(&six), Err(SweepError::TooFewJoints(6)));
}

fn refused(args: &[&str], needle: &str) {
    let out = assur(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{args:?}: one line: {err}");
    assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
}

#[test]
fn bad_command_lines_get_one_line_and_exit_2() {
    refused(
        &seed_sweep(&["--joints", "j3,elbow"]),
        "joint `elbow` is not a moving joint",
    );
    refused(&seed_sweep(&["--joints", "j3"]), "--joints `j3` is not A,B");
    refused(&seed_sweep(&["--joints", "j3,j3"]), "must differ");
    refused(
        &seed_sweep(&["--joints", "j3,j4", "--range", "-5:1,0:1"]),
        "range -5:1 of joint `j3`",
    );
    refused(
        &seed_sweep(&["--joints", "j3,j4", "--range", "1:0,0:1"]),
        "increasing range",
    );
    refused(
        &seed_sweep(&["--joints", "j3,j4", "--range", "0:1"]),
        "is not lo:hi,lo:hi",
    );
    refused(
        &seed_sweep(&["--joints", "j3,j4", "--range", "0:nan,0:1"]),
        "not finite",
    );
    refused(
        &seed_sweep(&["--joints", "j3,j4", "--grid", "0"]),
        "grid of 0 points",
    );
    refused(
        &seed_sweep(&["--joints", "j3,j4", "--grid", "8x5000"]),
        "grid of 5000 points",
    );
    refused(
        &seed_sweep(&["--joints", "j3,j4", "--grid", "ten"]),
        "is not N or NxM",
    );
    refused(
        &seed_sweep(&["--joints", "j3,j4", "--csv", "/nonexistent/dir/a.csv"]),
        "cannot write /nonexistent/dir/a.csv",
    );
    refused(
        &[
            "sweep",
            "urdf/p6r.urdf",
            "--q",
            "0,0,nan,0,0,0,0",
            "--plane-angles",
            "0,0",
            "--joints",
            "j3,j4",
        ],
        "--q: entry 3 `nan` is not finite",
    );
    refused(
        &[
            "sweep",
            "urdf/p6r.urdf",
            "--q",
            "0,0,0,0,0,0",
            "--plane-angles",
            "0,0",
            "--joints",
            "j3,j4",
        ],
        "--q has 6 values",
    );
    refused(
        &[
            "sweep",
            "urdf/p6r.urdf",
            "--q",
            SEED_Q,
            "--plane-angles",
            "inf,0",
            "--joints",
            "j3,j4",
        ],
        "not finite",
    );
}
