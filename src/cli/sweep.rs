//! `assur sweep`: a singularity map over two joints, as CSV, PNG and a Rerun recording.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};

use assur::io::map_csv;
use assur::io::plot::{self, Picture, Value};
use assur::io::scene;
use assur::kinematics::{JointKind, Robot};
use assur::sim::{self, Observer, StepView};
use assur::sweep::curves::{self, Curve};
use assur::sweep::{self as map, Axis, Evaluator, Spec, SweepError};

use super::{SeedArgs, SeedSystem, check_writable, parse_list, seed_system};

/// The grid per joint when `--grid` is not given.
const DEFAULT_GRID: usize = 256;

/// Arguments of `assur sweep`.
#[derive(clap::Args)]
pub struct SweepArgs {
    #[command(flatten)]
    seed: SeedArgs,
    /// The two swept joints, A,B (names): A along the horizontal axis, B the vertical.
    #[arg(long)]
    joints: String,
    /// The ranges lo:hi,lo:hi of A and B (rad or m), inside the joints' limits. Default: the
    /// limits, clamped to one turn.
    #[arg(long, allow_hyphen_values = true)]
    range: Option<String>,
    /// Grid points per joint: N (N × N) or NxM (N along A, M along B), 2 to 4096 each.
    #[arg(long)]
    grid: Option<String>,
    /// Write the map as CSV (one row per cell).
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Draw the map as PNG.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Save the map (picture and tensors) as a Rerun recording.
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// The value of the heat map.
    #[arg(long, value_enum, default_value_t)]
    value: Value,
    /// Draw the path of this scene's run in the two joints (the scene's robot must have them).
    #[arg(long)]
    path: Option<PathBuf>,
}

fn parse_grid(text: &str) -> Result<(usize, usize)> {
    let n = |s: &str| -> Result<usize> {
        s.trim()
            .parse::<usize>()
            .with_context(|| format!("--grid `{text}` is not N or NxM (whole numbers)"))
    };
    match text.split_once(['x', 'X']) {
        Some((a, b)) => Ok((n(a)?, n(b)?)),
        None => {
            let v = n(text)?;
            Ok((v, v))
        }
    }
}

fn parse_ranges(text: &str) -> Result<[(f64, f64); 2]> {
    let parts: Vec<&str> = text.split(',').collect();
    if parts.len() != 2 {
        bail!("--range `{text}` is not lo:hi,lo:hi");
    }
    let one = |p: &str| -> Result<(f64, f64)> {
        let (lo, hi) = p
            .split_once(':')
            .with_context(|| format!("--range: `{p}` is not lo:hi"))?;
        let v = parse_list("--range", &format!("{lo},{hi}"))?;
        Ok((v[0], v[1]))
    };
    Ok([one(parts[0])?, one(parts[1])?])
}

fn joint_index(robot: &Robot, name: &str) -> Result<usize, SweepError> {
    robot
        .joint_id(name)
        .map(|j| j.0)
        .map_err(|_| SweepError::UnknownJoint {
            name: name.to_string(),
            joints: robot
                .joints
                .iter()
                .map(|j| j.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// Records the two swept joints' values of every step of a run.
struct PathRecorder {
    joints: [usize; 2],
    points: Vec<(f64, f64)>,
    postures: Vec<Vec<f64>>,
}

impl Observer for PathRecorder {
    fn step(&mut self, _scene: &sim::Scene, v: &StepView<'_>) {
        self.points.push((v.q[self.joints[0]], v.q[self.joints[1]]));
        self.postures.push(v.q.to_vec());
    }
}

/// A run's path in the two swept joints, and where along it the seed's system came closest to
/// a singularity (its own postures, all joints).
struct RunPath {
    points: Vec<(f64, f64)>,
    sigma_min: f64,
    at: f64,
}

/// Runs `scene_path` and returns its path in the joints named `names`.
fn run_path(scene_path: &Path, names: [&str; 2], spec: &Spec, robot: &Robot) -> Result<RunPath> {
    let scene = scene::load(scene_path)?;
    let index = |n: &str| {
        scene
            .robot
            .joint_id(n)
            .map(|j| j.0)
            .with_context(|| format!("--path: the robot of {} has no joint `{n}`", scene_path.display()))
    };
    if scene.robot.dof() != robot.dof() {
        bail!(
            "--path: the robot of {} has {} moving joints, the swept one {}",
            scene_path.display(),
            scene.robot.dof(),
            robot.dof()
        );
    }
    let mut rec = PathRecorder {
        joints: [index(names[0])?, index(names[1])?],
        points: Vec::new(),
        postures: Vec::new(),
    };
    sim::run(&scene, Some(&mut rec))?;
    let mut ev = Evaluator::new(robot, spec)?;
    let mut closest = (f64::INFINITY, 0.0);
    for (k, q) in rec.postures.iter().enumerate() {
        let m = ev.at_posture(q)?;
        if m.sigma_min < closest.0 {
            closest = (m.sigma_min, k as f64 * scene.dt);
        }
    }
    Ok(RunPath {
        points: rec.points,
        sigma_min: closest.0,
        at: closest.1,
    })
}

/// `assur sweep`.
pub fn sweep(args: &SweepArgs) -> Result<()> {
    let SeedSystem {
        robot,
        q,
        angles,
        attach,
        closed,
    } = seed_system(&args.seed)?;
    let names: Vec<&str> = args.joints.split(',').map(str::trim).collect();
    let [na, nb] = names[..] else {
        bail!("--joints `{}` is not A,B (two joint names)", args.joints);
    };
    let joints = [joint_index(&robot, na)?, joint_index(&robot, nb)?];
    let ranges = match &args.range {
        Some(r) => parse_ranges(r)?,
        None => joints.map(|j| Axis::default_range(&robot, j)),
    };
    let grid = match &args.grid {
        Some(g) => parse_grid(g)?,
        None => (DEFAULT_GRID, DEFAULT_GRID),
    };
    let spec = Spec {
        q,
        axes: [0, 1].map(|k| Axis {
            joint: joints[k],
            range: ranges[k],
            points: [grid.0, grid.1][k],
        }),
        plane_angles: angles,
        attach,
    };
    spec.validate(&robot)?;
    for p in [&args.csv, &args.png, &args.rrd] {
        check_writable(p.as_deref())?;
    }
    #[cfg(not(feature = "rerun"))]
    if args.rrd.is_some() {
        bail!("this assur was built without the `rerun` feature: --rrd is unavailable");
    }
    let path = match &args.path {
        Some(s) => Some(run_path(s, [na, nb], &spec, &robot)?),
        None => None,
    };

    let started = Instant::now();
    let m = map::sweep(&robot, &spec)?;
    let seconds = started.elapsed().as_secs_f64();
    let cells = spec.cells();
    println!(
        "det(K N_sa) over {na} × {nb}: {} × {} cells in {seconds:.3} s ({:.2} M cells/s on {} threads)",
        grid.0,
        grid.1,
        cells as f64 / seconds / 1e6,
        rayon::current_num_threads()
    );
    let (min_sigma, max_sigma) = m
        .sigma_min
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(lo, hi), s| (lo.min(*s), hi.max(*s)));
    let min_det = m.det.iter().fold(f64::INFINITY, |lo, d| lo.min(d.abs()));
    println!(
        "|det| {min_det:.3e} … {:.3e}   σ_min {min_sigma:.3e} … {max_sigma:.3e}",
        m.scale()
    );
    let curves: Vec<Curve> = closed.map(|d| curves::p6r_curves(&d, &spec)).unwrap_or_default();
    for c in &curves {
        let what = if c.everywhere {
            "on the whole map".to_string()
        } else {
            format!("{} segments", c.segments.len())
        };
        println!("closed form     {:<40} {what}", plot::family_label(c.family));
    }
    if let Some(p) = &path {
        println!(
            "path            smallest σ_min of this system along the run {:.3e} at t = {:.3} s",
            p.sigma_min, p.at
        );
    }
    if let Some(p) = &args.csv {
        map_csv::write(&m, [na, nb], closed.as_ref(), p)?;
    }
    let unit = |j: usize| match robot.joints[j].kind {
        JointKind::Revolute => "rad",
        JointKind::Prismatic => "m",
    };
    let path_label = args
        .path
        .as_ref()
        .map(|p| format!("path of {}", p.file_stem().unwrap_or_default().to_string_lossy()));
    let title = format!(
        "{} — {} over {na}, {nb}; plane θx = {:.3}, θy = {:.3}",
        robot.name,
        args.value.label(),
        angles.0,
        angles.1
    );
    let picture = Picture {
        map: &m,
        axes: [(na, unit(joints[0])), (nb, unit(joints[1]))],
        value: args.value,
        curves: &curves,
        path: path
            .as_ref()
            .zip(path_label.as_deref())
            .map(|(p, l)| (l, p.points.as_slice())),
        title: &title,
    };
    let rgb = match &args.png {
        Some(p) => Some(plot::write_png(&picture, p)?),
        None if args.rrd.is_some() => Some(plot::render(&picture)?),
        None => None,
    };
    #[cfg(feature = "rerun")]
    if let (Some(p), Some(rgb)) = (&args.rrd, &rgb) {
        let rec = rerun::RecordingStreamBuilder::new("assur/sweep")
            .save(p)
            .with_context(|| format!("cannot write {}", p.display()))?;
        assur::io::log_map::log_map(&rec, &m, [na, nb], rgb, plot::SIZE)?;
        rec.flush_blocking()?;
    }
    #[cfg(not(feature = "rerun"))]
    let _ = rgb;
    let written: Vec<String> = [&args.csv, &args.png, &args.rrd]
        .into_iter()
        .flatten()
        .map(|p| p.display().to_string())
        .collect();
    if !written.is_empty() {
        println!("wrote           {}", written.join(", "));
    }
    Ok(())
}
