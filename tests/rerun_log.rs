//! The Rerun recording of a run, decoded back: one transform per logged step for every link,
//! every plot with one value per logged step, static shapes once, the events, and a saved
//! `.rrd` of the seed scene. Logging must not change the run.
#![cfg(feature = "rerun")]

mod common;

use std::collections::{BTreeMap, BTreeSet};

use assur::io::log::RerunLogger;
use assur::io::scene::{self, Scene};
use assur::sim::{self, Observer, StepView, Summary};
use common::{assur, crate_path};
use rerun::log::{Chunk, LogMsg};

/// Every message of a saved .rrd, each of which must decode.
fn read_rrd(path: &std::path::Path) -> Vec<LogMsg> {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    rerun::external::re_log_encoding::DecoderApp::decode_eager(file)
        .unwrap()
        .map(|m| m.expect("every message decodes"))
        .collect()
}

/// Per entity: (static rows, temporal rows) for each component name.
type Table = BTreeMap<String, BTreeMap<String, (usize, usize)>>;

fn tabulate(msgs: impl IntoIterator<Item = LogMsg>) -> Table {
    let mut t: Table = BTreeMap::new();
    for m in msgs {
        // The recording only: the blueprint (layout) store has entities of its own.
        if let LogMsg::ArrowMsg(store, a) = m
            && store.kind() == rerun::StoreKind::Recording
        {
            let chunk = Chunk::from_arrow_msg(&a).expect("decodes");
            let path = chunk.entity_path().to_string();
            let e = t.entry(path.trim_start_matches('/').to_string()).or_default();
            for d in chunk.component_descriptors() {
                let rows = chunk.num_rows();
                let slot = e.entry(d.component.to_string()).or_insert((0, 0));
                if chunk.is_static() {
                    slot.0 += rows;
                } else {
                    slot.1 += rows;
                }
            }
        }
    }
    t
}

/// Counts the events the run reports, and forwards each step to the logger.
struct Tee<'a> {
    logger: &'a mut RerunLogger,
    events: usize,
}

impl Observer for Tee<'_> {
    fn start(&mut self, scene: &Scene) {
        self.logger.start(scene);
    }
    fn step(&mut self, scene: &Scene, r: &StepView<'_>) {
        self.events += r.events.len();
        self.logger.step(scene, r);
    }
}

fn without_wall_time(mut s: Summary) -> Summary {
    s.wall_time = 0.0;
    s
}

#[test]
fn memory_recording_holds_every_entity_once_per_logged_step() {
    let scene = scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    let (rec, storage) = rerun::RecordingStreamBuilder::new("assur_test").memory().unwrap();
    let mut logger = RerunLogger::new(rec, 5);
    let mut tee = Tee {
        logger: &mut logger,
        events: 0,
    };
    let logged_summary = sim::run(&scene, Some(&mut tee)).unwrap();
    let events = tee.events;
    let steps = logger.logged_steps();
    logger.finish().unwrap();
    let t = tabulate(storage.take());
    if std::env::var_os("ASSUR_DUMP").is_some() {
        for (e, c) in &t {
            eprintln!("{e}: {c:?}");
        }
    }
    // 1751 steps logged every 5th, plus the last and the steps with events.
    assert!(steps > 1750 / 5, "{steps}");
    let translation = |e: &str| t.get(e).and_then(|c| c.get("Transform3D:translation")).copied();
    for l in &scene.robot.links {
        let e = format!("world/robot/{}", assur::io::log::entity_name(&l.name));
        assert_eq!(translation(&e), Some((0, steps)), "{e}");
    }
    let mut plots = vec![
        "metrics/z_c_rate".to_string(),
        "metrics/active_chains".into(),
        "metrics/escape/active".into(),
        "metrics/det".into(),
        "metrics/sigma_min".into(),
        "metrics/error/position".into(),
        "metrics/error/orientation".into(),
    ];
    for j in &scene.robot.joints {
        plots.push(format!("joints/q/{}", j.name));
        plots.push(format!("joints/qdot/{}", j.name));
    }
    for l in scene
        .robot
        .links
        .iter()
        .filter(|l| l.body > 0 && !l.collisions.is_empty())
    {
        plots.push(format!("metrics/clearance/{}/plane", l.name));
    }
    for p in &plots {
        let rows = t.get(p).and_then(|c| c.get("Scalars:scalars")).copied();
        assert_eq!(rows, Some((0, steps)), "{p}");
    }
    // Static shapes once each; the link3 cylinder and the plane.
    assert_eq!(t["world/robot/link3/collision/0"]["Cylinders3D:lengths"], (1, 0));
    assert_eq!(t["world/robot/link4/collision/1"]["Cylinders3D:lengths"], (1, 0));
    assert_eq!(
        t["world/robot/link5/collision/0"]["Ellipsoids3D:half_sizes"],
        (1, 0)
    );
    assert_eq!(t["world/obstacles/plane/shape"]["Boxes3D:half_sizes"], (1, 0));
    assert_eq!(t["world/obstacles/plane/normal"]["Arrows3D:vectors"], (1, 0));
    assert_eq!(t["world"]["ViewCoordinates:xyz"], (1, 0));
    assert_eq!(t["world/task/path"]["LineStrips3D:strips"], (1, 0));
    assert_eq!(t["world/robot/tool0"]["TransformAxes3D:axis_length"], (1, 0));
    // The avoidance geometry every tenth logged step, plus the steps with events and the last.
    let (static_rows, witness_rows) = t["world/avoidance/witness"]["LineStrips3D:strips"];
    assert_eq!(static_rows, 0);
    assert!(
        witness_rows >= steps / 10 && witness_rows <= steps / 10 + events + 2,
        "{witness_rows} witness rows for {steps} steps and {events} events"
    );
    assert_eq!(t["world/task/target"]["Transform3D:translation"], (0, steps));
    // The events the run reported, one text line each.
    assert!(events > 0, "the seed scene activates its pair");
    assert_eq!(t["events"]["TextLog:text"], (0, events));
    // Logging does not change the run.
    let plain = sim::run(&scene, None).unwrap();
    assert_eq!(without_wall_time(plain), without_wall_time(logged_summary));
}

/// A violation kept in time is recorded with its witness: `world/witness/<link>`, one pose
/// per witness posture for every link, the collision shapes once (the ghost); a run with no
/// violation records none.
#[test]
fn a_violation_kept_in_time_is_recorded_with_its_witness() {
    let scene = scene::load(crate_path("scenes/p6r_two_obstacles_one_dof.toml")).unwrap();
    let (rec, storage) = rerun::RecordingStreamBuilder::new("assur_test").memory().unwrap();
    let mut logger = RerunLogger::new(rec, 10);
    let summary = sim::run(&scene, Some(&mut logger)).unwrap();
    let a = summary.avoidability.as_ref().expect("judged");
    assert_eq!(a.kept_in_time, Some(true));
    let n = logger.log_witness(&scene, &summary).unwrap();
    assert_eq!(n, a.witness.len());
    assert!(n > 100, "{n} postures");
    logger.finish().unwrap();
    let t = tabulate(storage.take());
    for l in &scene.robot.links {
        let e = format!("world/witness/{}", assur::io::log::entity_name(&l.name));
        let rows = t.get(&e).and_then(|c| c.get("Transform3D:translation")).copied();
        assert_eq!(rows, Some((0, n)), "{e}");
    }
    assert_eq!(
        t["world/witness/link3/collision/0"]["Cylinders3D:lengths"],
        (1, 0)
    );
    let plain = scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    let (rec, _storage) = rerun::RecordingStreamBuilder::new("assur_test").memory().unwrap();
    let mut logger = RerunLogger::new(rec, 10);
    let summary = sim::run(&plain, Some(&mut logger)).unwrap();
    assert_eq!(logger.log_witness(&plain, &summary).unwrap(), 0);
}

#[test]
fn saved_rrd_of_the_seed_scene_decodes_with_the_same_entities() {
    let scene = scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    let path = std::env::temp_dir().join(format!("assur-{}.rrd", std::process::id()));
    let rec = rerun::RecordingStreamBuilder::new("assur_test")
        .save(&path)
        .unwrap();
    let mut logger = RerunLogger::new(rec, 1);
    sim::run(&scene, Some(&mut logger)).unwrap();
    let steps = logger.logged_steps();
    logger.finish().unwrap();
    let t = tabulate(read_rrd(&path));
    assert_eq!(steps, 1751);
    for l in &scene.robot.links {
        let e = format!("world/robot/{}", assur::io::log::entity_name(&l.name));
        assert_eq!(t[&e]["Transform3D:translation"], (0, steps), "{e}");
    }
    // Same entity set as the in-memory recording.
    let (rec, storage) = rerun::RecordingStreamBuilder::new("assur_test").memory().unwrap();
    let mut logger = RerunLogger::new(rec, 1);
    sim::run(&scene, Some(&mut logger)).unwrap();
    logger.finish().unwrap();
    let mem = tabulate(storage.take());
    let a: BTreeSet<_> = t.keys().collect();
    let b: BTreeSet<_> = mem.keys().collect();
    assert_eq!(a, b);
    std::fs::remove_file(&path).ok();
}

#[test]
fn cli_saves_an_rrd_and_explains_a_missing_viewer() {
    let path = std::env::temp_dir().join(format!("assur-cli-{}.rrd", std::process::id()));
    let out = assur(&[
        "run",
        "scenes/p6r_plane.toml",
        "--quiet",
        "--log-every",
        "10",
        "--rrd",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let n = read_rrd(&path).len();
    assert!(n > 10, "{n} messages");
    std::fs::remove_file(&path).ok();
    // No `rerun` executable on PATH: a one-line error that says how to get it.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_assur"))
        .args(["run", "scenes/p6r_plane.toml", "--quiet", "--spawn"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("PATH", "")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("pip install rerun-sdk==0.36.3"), "{err}");
}

#[test]
fn sweep_saves_its_map_as_an_image_and_two_tensors() {
    let path = std::env::temp_dir().join(format!("assur-sweep-{}.rrd", std::process::id()));
    let out = assur(&[
        "sweep",
        "urdf/p6r.urdf",
        "--q",
        "0,0.3,1.2,-1.6,0.1,0.9,0",
        "--plane-angles",
        "1.5707963267948966,0.15",
        "--joints",
        "j3,j4",
        "--grid",
        "30x20",
        "--rrd",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = tabulate(read_rrd(&path));
    assert_eq!(t["sweep/picture"]["Image:buffer"], (1, 0));
    for e in ["sweep/det", "sweep/sigma_min"] {
        assert_eq!(t[e]["Tensor:data"], (1, 0), "{e}");
    }
    std::fs::remove_file(&path).ok();
}

/// Peak resident memory (kB) of `assur run SCENE --quiet --rrd FILE` for the seed's circle
/// with the sim duration set to `seconds`.
fn rrd_run_peak_kb(seconds: f64) -> i64 {
    let text = std::fs::read_to_string(crate_path("scenes/p6r_circle_100_turns.toml")).unwrap();
    let mut scene = text.replace("[expect]", "[unused]");
    let sim = scene.find("[sim]").unwrap();
    let at = sim + scene[sim..].find("duration = 200.0").unwrap();
    scene.replace_range(
        at..at + "duration = 200.0".len(),
        &format!("duration = {seconds:.1}"),
    );
    let scene = scene.split("[unused]").next().unwrap().to_string();
    let dir = std::env::temp_dir().join(format!("assur-rrd-soak-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (toml, rrd) = (dir.join("soak.toml"), dir.join("soak.rrd"));
    std::fs::write(
        &toml,
        scene.replace("../urdf/", &format!("{}/urdf/", env!("CARGO_MANIFEST_DIR"))),
    )
    .unwrap();
    let out = std::process::Command::new("/usr/bin/time")
        .args(["-f", "%M"])
        .arg(env!("CARGO_BIN_EXE_assur"))
        .args(["run", "--quiet", "--rrd"])
        .arg(&rrd)
        .arg(&toml)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::remove_dir_all(&dir).ok();
    String::from_utf8_lossy(&out.stderr)
        .lines()
        .last()
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

/// `--rrd` memory stays bounded on long runs (issue 10): 2×10⁵ and 4×10⁵ logged steps peak
/// within 4 MB of each other (the footer's manifest is left out beyond 10⁵ logged steps).
/// Ignored by default (about 25 s; needs /usr/bin/time): `cargo test --release --test
/// rerun_log -- --ignored --nocapture`.
#[test]
#[ignore]
fn long_rrd_runs_keep_memory_flat() {
    let (short, long) = (rrd_run_peak_kb(400.0), rrd_run_peak_kb(800.0));
    eprintln!("peak resident memory: 2×10⁵ steps {short} kB, 4×10⁵ steps {long} kB");
    assert!(long <= short + 4096, "grew from {short} kB to {long} kB");
}

/// A point-cloud obstacle is drawn as its points (static), each with the cloud's radius.
#[test]
fn a_cloud_obstacle_is_recorded_as_its_points() {
    let scene = scene::load(crate_path("scenes/p6r_box_cloud.toml")).unwrap();
    let (rec, storage) = rerun::RecordingStreamBuilder::new("assur_test").memory().unwrap();
    let mut logger = RerunLogger::new(rec, 50);
    sim::run(&scene, Some(&mut logger)).unwrap();
    logger.finish().unwrap();
    let t = tabulate(storage.take());
    let shape = &t["world/obstacles/box_cloud/shape"];
    assert_eq!(shape["Points3D:positions"], (1, 0), "{shape:?}");
    assert_eq!(shape["Points3D:radii"], (1, 0), "{shape:?}");
    assert!(t.contains_key("world/obstacles/box_cloud"));
}
