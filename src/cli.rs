//! Command-line front end: argument parsing, human and JSON output, exit codes.
//!
//! Exit codes: 0 success, 1 a run failed an expectation or collided (`run`, `check`), 2 bad
//! input (one line on stderr naming what is wrong).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use serde::Serialize;

use assur::Method;
use assur::davies::p6r;
use assur::davies::solver;
use assur::davies::system::RobotSystem;
use assur::davies::virtual_chain::{CollisionChain, TaskMask, plane_frame};
use assur::io::scene::{self, Scene};
use assur::io::urdf::{self, LoadOptions};
use assur::kinematics::Robot;
use assur::sim::{self, Summary};
use assur::spatial::screw::Pose;
use nalgebra::Vector3;

mod check;
mod sweep;

#[derive(Parser)]
#[command(
    name = "assur",
    version,
    about = "Screw-theory redundancy resolution with Assur virtual chains"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Options that pick the chain out of a URDF.
#[derive(clap::Args)]
struct ChainArgs {
    /// The URDF file.
    urdf: PathBuf,
    /// Base link of the chain (default: the tree's root).
    #[arg(long)]
    base: Option<String>,
    /// Tip link of the chain (default: the single leaf).
    #[arg(long)]
    tip: Option<String>,
    /// Extra folder to search for package:// meshes (repeatable).
    #[arg(long = "package-path")]
    package_paths: Vec<PathBuf>,
    /// Hold an off-chain joint (a finger) at a value, as NAME=VALUE (repeatable; default 0).
    #[arg(long = "held", value_parser = parse_held)]
    held: Vec<(String, f64)>,
}

fn parse_held(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}` is not NAME=VALUE"))?;
    let v: f64 = value
        .trim()
        .parse()
        .map_err(|_| format!("`{value}` in `{s}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("`{value}` in `{s}` is not finite"));
    }
    Ok((name.trim().to_string(), v))
}

impl ChainArgs {
    fn load(&self) -> Result<Robot> {
        let options = LoadOptions {
            base: self.base.clone(),
            tip: self.tip.clone(),
            package_paths: self.package_paths.clone(),
            held: self.held.iter().cloned().collect(),
        };
        let robot = urdf::load(&self.urdf, &options)?;
        for w in &robot.warnings {
            eprintln!("warning: {w}");
        }
        Ok(robot)
    }
}

#[derive(Subcommand)]
enum Command {
    /// Forward kinematics: tip pose, joint screws and link poses at a posture.
    Fk {
        #[command(flatten)]
        chain: ChainArgs,
        /// Joint values in chain order, comma separated (radians, metres).
        #[arg(long, allow_hyphen_values = true)]
        q: String,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Run a scene: the arm along its task, avoiding obstacles; prints the run summary. Exit
    /// code 1 if an expectation fails or a link went inside an obstacle (unless expected).
    Run {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Write the summary as one JSON object to this file (`-` for stdout).
        #[arg(long)]
        json: Option<PathBuf>,
        /// No summary table and no progress on stderr.
        #[arg(long)]
        quiet: bool,
        /// Override the scene's `[solver] method`.
        #[arg(long, value_enum)]
        method: Option<Method>,
        /// Refuse scenes of more steps than this (duration / dt).
        #[arg(long, default_value_t = sim::DEFAULT_MAX_STEPS)]
        max_steps: u64,
        /// Where the run's violation was avoidable in time: write the motion the verdict in
        /// time found (task and clearance kept from the start; `t` and the joints, CSV, a
        /// row every 0.02 s) to this file.
        #[arg(long)]
        witness: Option<PathBuf>,
        #[command(flatten)]
        log: LogArgs,
    },
    /// Run every scene (files, or folders of *.toml; in parallel, optionally one shard of
    /// them) and print a table of expectations, optionally JUnit XML and an HTML report; exit
    /// code 1 if any expectation fails or a run collided unexpectedly, 2 if a scene cannot be
    /// loaded.
    Check(Box<check::CheckArgs>),
    /// The seed's system at a posture: task chain at the tip, plane collision chain at a
    /// link; prints det(K N_sa), the singularity monitor, K's reciprocal screws, K N_sa, K N_p.
    Analyze {
        #[command(flatten)]
        seed: SeedArgs,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// A singularity map: det(K N_sa) and σ_min of the `analyze` system over a grid of two
    /// joints (the others at --q), as CSV, PNG (with the P6R's closed-form singular curves)
    /// and a Rerun recording.
    Sweep(Box<sweep::SweepArgs>),
}

/// Where the Rerun recording of a run goes.
#[derive(clap::Args, Default)]
struct LogArgs {
    /// Save the recording to this .rrd file.
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// Open the stock Rerun viewer (`rerun` on PATH) and stream to it.
    #[arg(long)]
    spawn: bool,
    /// Stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long)]
    connect: Option<String>,
    /// Log every N-th step only (steps with events and the last step are always logged).
    #[arg(long, default_value_t = 1)]
    log_every: usize,
}

impl LogArgs {
    fn wanted(&self) -> bool {
        self.rrd.is_some() || self.spawn || self.connect.is_some()
    }
}

/// Parses a comma-separated list of finite numbers, naming the bad entry.
pub fn parse_list(flag: &str, text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .enumerate()
        .map(|(i, s)| {
            let v: f64 = s
                .trim()
                .parse()
                .with_context(|| format!("{flag}: entry {} `{}` is not a number", i + 1, s.trim()))?;
            if !v.is_finite() {
                bail!("{flag}: entry {} `{}` is not finite", i + 1, s.trim());
            }
            // Joint values, angles and points: beyond 10⁶ no posture or placement is meant.
            if v.abs() > 1e6 {
                bail!(
                    "{flag}: entry {} `{}` is out of range (|x| ≤ 1e6)",
                    i + 1,
                    s.trim()
                );
            }
            Ok(v)
        })
        .collect()
}

/// Checks that a list has one value per moving joint, naming the joints when it does not.
fn check_len(flag: &str, q: &[f64], robot: &Robot) -> Result<()> {
    if q.len() != robot.dof() {
        let names: Vec<&str> = robot.joints.iter().map(|j| j.name.as_str()).collect();
        bail!(
            "{flag} has {} values but the chain has {} moving joints ({})",
            q.len(),
            robot.dof(),
            names.join(", ")
        );
    }
    Ok(())
}

#[derive(Serialize)]
struct PoseJson {
    translation: [f64; 3],
    rotation: [[f64; 3]; 3],
}

impl From<&Pose> for PoseJson {
    fn from(p: &Pose) -> Self {
        let r = p.rotation.matrix();
        PoseJson {
            translation: p.translation.vector.into(),
            rotation: [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]),
        }
    }
}

#[derive(Serialize)]
struct FkJson {
    joints: Vec<String>,
    tip: String,
    pose: PoseJson,
    screws: Vec<[f64; 6]>,
    links: BTreeMap<String, PoseJson>,
}

fn fk(chain: &ChainArgs, q: &str, json: bool) -> Result<()> {
    let robot = chain.load()?;
    let q = parse_list("--q", q)?;
    check_len("--q", &q, &robot)?;
    let k = robot.forward(&q)?;
    let tip = robot.tip_pose(&k);
    let screws: Vec<[f64; 6]> = k
        .screws
        .column_iter()
        .map(|c| [c[0], c[1], c[2], c[3], c[4], c[5]])
        .collect();
    if json {
        let out = FkJson {
            joints: robot.joints.iter().map(|j| j.name.clone()).collect(),
            tip: robot.link(robot.tip).name.clone(),
            pose: (&tip).into(),
            screws,
            links: (0..robot.links.len())
                .map(|i| {
                    let id = assur::kinematics::LinkId(i);
                    (robot.link(id).name.clone(), (&robot.link_pose(&k, id)).into())
                })
                .collect(),
        };
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    println!(
        "robot `{}`: {} moving joints, base `{}`, tip `{}`",
        robot.name,
        robot.dof(),
        robot.link(robot.base).name,
        robot.link(robot.tip).name
    );
    println!("{:<16} {:>10}   screw [ω; v] in the base frame", "joint", "q");
    for ((j, qi), s) in robot.joints.iter().zip(&q).zip(&screws) {
        let s: Vec<String> = s.iter().map(|x| format!("{x:8.4}")).collect();
        println!("{:<16} {:>10.5}   [{}]", j.name, qi, s.join(" "));
    }
    let t = tip.translation.vector;
    println!("tip position   [{:.6}, {:.6}, {:.6}] m", t.x, t.y, t.z);
    let r = tip.rotation.matrix();
    for i in 0..3 {
        let label = if i == 0 { "tip rotation" } else { "" };
        println!(
            "{label:<14} [{:9.6} {:9.6} {:9.6}]",
            r[(i, 0)],
            r[(i, 1)],
            r[(i, 2)]
        );
    }
    Ok(())
}

#[derive(Serialize)]
struct AnalyzeJson {
    det: f64,
    det_closed_form: Option<f64>,
    factors: Option<p6r::Factors>,
    sigma_min: f64,
    condition: Option<f64>,
    reciprocal_screws: Vec<[f64; 6]>,
    kn_sa: Vec<Vec<f64>>,
    kn_p: Vec<Vec<f64>>,
    network_shape: [usize; 2],
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// Parses `LINK:x,y,z`.
fn parse_attach(robot: &Robot, text: &str) -> Result<(assur::kinematics::LinkId, Vector3<f64>)> {
    let (link, point) = text
        .rsplit_once(':')
        .with_context(|| format!("--attach `{text}` is not LINK:x,y,z"))?;
    let p = parse_list("--attach", point)?;
    if p.len() != 3 {
        bail!("--attach point has {} coordinates, expected 3", p.len());
    }
    Ok((robot.link_id(link)?, Vector3::new(p[0], p[1], p[2])))
}

/// The options of the seed's system (`analyze`, `sweep`): the chain, the posture, the plane,
/// the attachment.
#[derive(clap::Args)]
struct SeedArgs {
    #[command(flatten)]
    chain: ChainArgs,
    /// Joint values in chain order, comma separated (radians, metres); for `sweep`, the
    /// values of the two swept joints are ignored.
    #[arg(long, allow_hyphen_values = true)]
    q: String,
    /// Plane angles θx,θy (rad): normal Rx(θx)·Ry(θy)·ẑ in the base frame.
    #[arg(long, allow_hyphen_values = true)]
    plane_angles: String,
    /// Attachment LINK:x,y,z of the plane chain (point in the link's frame). Default for the
    /// P6R: link 3 at the $4 axis (the seed's elbow).
    #[arg(long, allow_hyphen_values = true)]
    attach: Option<String>,
}

/// The seed's system as the command line gives it: the robot, the posture, the plane angles,
/// the attachment (the P6R's elbow by default), and the P6R's dimensions where the closed
/// form of Eq. 31 holds (a P6R with the chain at the elbow).
struct SeedSystem {
    robot: Robot,
    q: Vec<f64>,
    angles: (f64, f64),
    attach: (assur::kinematics::LinkId, Vector3<f64>),
    closed: Option<p6r::Dims>,
}

fn seed_system(args: &SeedArgs) -> Result<SeedSystem> {
    let owned = args.chain.load()?;
    let robot = &owned;
    let q = parse_list("--q", &args.q)?;
    check_len("--q", &q, robot)?;
    let angles = parse_list("--plane-angles", &args.plane_angles)?;
    if angles.len() != 2 {
        bail!("--plane-angles has {} values, expected θx,θy", angles.len());
    }
    let dims = p6r::detect(robot);
    let (link, local_point) = match (args.attach.as_deref(), dims) {
        (Some(a), _) => parse_attach(robot, a)?,
        (None, Some(_)) => p6r::elbow(robot)?,
        (None, None) => bail!("--attach LINK:x,y,z is required: `{}` is not the P6R", robot.name),
    };
    let at_elbow = p6r::elbow(robot).is_ok_and(|(l, p)| l == link && (p - local_point).norm() < 1e-12);
    Ok(SeedSystem {
        robot: owned,
        q,
        angles: (angles[0], angles[1]),
        attach: (link, local_point),
        closed: dims.filter(|_| at_elbow),
    })
}

fn analyze(seed: &SeedArgs, json: bool) -> Result<()> {
    let SeedSystem {
        robot,
        q,
        angles: (tx, ty),
        attach: (link, local_point),
        closed,
    } = seed_system(seed)?;
    let collision = CollisionChain {
        link,
        local_point,
        frame: plane_frame(tx, ty),
    };
    let mut sys = RobotSystem::new(&robot, TaskMask::POSE, vec![collision])?;
    let k = robot.forward(&q)?;
    sys.update(&robot, &k);
    let a = sys.analyze()?;
    let m = solver::monitor(&a.kn_sa);
    let closed = closed.map(|d| {
        let q7: [f64; 7] = std::array::from_fn(|i| q[i]);
        (
            p6r::det_closed_form(&d, &q7, tx, ty),
            p6r::factors(&d, &q7, tx, ty),
        )
    });
    let reciprocal: Vec<[f64; 6]> = a
        .annihilator
        .blocks
        .iter()
        .flat_map(|b| b.reciprocal.iter().map(|w| std::array::from_fn(|i| w[i])))
        .collect();
    if json {
        let out = AnalyzeJson {
            det: m.det,
            det_closed_form: closed.map(|c| c.0),
            factors: closed.map(|c| c.1),
            sigma_min: m.sigma_min,
            condition: m.condition,
            reciprocal_screws: reciprocal,
            kn_sa: rows(&a.kn_sa),
            kn_p: rows(&a.kn_p),
            network_shape: [a.n.nrows(), a.n.ncols()],
        };
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    println!(
        "network matrix N: {} × {} ({} circuits); K N_sa: {} × {}",
        a.n.nrows(),
        a.n.ncols(),
        sys.mechanism.circuits.len(),
        a.kn_sa.nrows(),
        a.kn_sa.ncols()
    );
    println!("det(K N_sa)     {:.12e}", m.det);
    if let Some((det, f)) = closed {
        println!("closed form     {det:.12e}   (Eq. 31 corrected)");
        println!(
            "factors         s3 = {:.6}, s6 = {:.6}, a2 + a3c3 + a4c34 = {:.6}, u·y4 = {:.6}",
            f.s3, f.s6, f.f3, f.u_dot_y4
        );
        let fams = p6r::families(&f, 1e-6);
        if !fams.is_empty() {
            println!("singular family {:?}", fams.iter().collect::<Vec<_>>());
        }
    }
    // The SVD's monitor always has the condition number.
    let condition = m.condition.map_or("not computed".into(), |c| format!("{c:.3e}"));
    println!("σ_min           {:.6e}   condition {condition}", m.sigma_min);
    for w in &reciprocal {
        let s: Vec<String> = w.iter().map(|x| format!("{x:9.5}")).collect();
        println!("reciprocal      [{}]", s.join(" "));
    }
    for (name, m) in [("K N_sa", &a.kn_sa), ("K N_p", &a.kn_p)] {
        println!("{name} ({} × {}):", m.nrows(), m.ncols());
        for r in rows(m) {
            let s: Vec<String> = r.iter().map(|x| format!("{x:9.5}")).collect();
            println!("  [{}]", s.join(" "));
        }
    }
    Ok(())
}

/// A progress bar on stderr (indicatif) for long runs when it is a terminal.
struct Progress(indicatif::ProgressBar);

impl sim::Observer for Progress {
    fn step(&mut self, _scene: &Scene, v: &sim::StepView<'_>) {
        if v.step.is_multiple_of(64) {
            self.0.set_position(v.step as u64);
            self.0.set_message(format!("{:.2}", v.t));
        }
    }
}

/// Prints the run's warnings on stderr: a start below the safety distance or inside an
/// obstacle, and every collision (at most 20 lines, then a count).
struct Warnings(usize);

impl sim::Observer for Warnings {
    fn step(&mut self, scene: &Scene, v: &sim::StepView<'_>) {
        for e in v.events {
            let show = match e {
                assur::Event::SafetyEntered { .. } => v.step == 0,
                assur::Event::Collision { .. } => true,
                _ => false,
            };
            if show {
                self.0 += 1;
                if self.0 <= 20 {
                    let obstacles: Vec<_> = v.obstacles.to_vec();
                    eprintln!(
                        "warning: t = {:.3} s: {}",
                        v.t,
                        e.describe(&scene.robot, &obstacles)
                    );
                }
            }
        }
    }
}

fn print_summary(s: &Summary) {
    println!(
        "scene `{}` ({}): {}",
        s.scene,
        s.method.as_str(),
        s.status.as_str()
    );
    match (&s.min_clearance, &s.min_clearance_at) {
        (Some(c), Some(at)) => println!(
            "  min clearance       {c:.6} m  ({} ↔ {} at t = {:.3} s)",
            at.link, at.obstacle, at.t
        ),
        _ => println!("  min clearance       no pair within the report distance"),
    }
    if let (Some(c), Some(at)) = (s.min_self_clearance, &s.min_self_clearance_at) {
        println!(
            "  min self clearance  {c:.6} m  ({} ↔ {} at t = {:.3} s)",
            at.link, at.obstacle, at.t
        );
    }
    println!(
        "  tracking error      max {:.3e} m, {:.3e} rad; final {:.3e} m, {:.3e} rad",
        s.max_position_error, s.max_orientation_error, s.final_position_error, s.final_orientation_error
    );
    println!("  min |det|, min σ    {:.4e}, {:.4e}", s.min_abs_det, s.min_sigma);
    if let Some(c) = &s.collision {
        println!(
            "  COLLISION           {} inside {} at t = {:.3} s, {:.3e} m deep at worst",
            c.link, c.obstacle, c.t, c.depth
        );
    }
    if let Some(a) = &s.avoidability {
        let verdict = if a.avoidable { "avoidable" } else { "unavoidable" };
        match (a.best_clearance, a.joint_distance) {
            (Some(c), Some(d)) => println!(
                "  {verdict:<19} at t = {:.3} s a posture with the tip on target is {c:.4} m clear, {d:.3} away in joint space (reach oracle)",
                a.t
            ),
            _ => println!(
                "  {verdict:<19} at t = {:.3} s no posture with the tip on target was found (reach oracle)",
                a.t
            ),
        }
        if let Some(c) = a.from_run_posture {
            println!(
                "  from own posture    the self-motion reaches {c:.4} m from the run's posture at that instant (reach oracle, local)"
            );
        }
        if let Some(c) = a.climb_from_run_posture {
            println!(
                "  by a climb          {c:.4} m through postures each as clear as the last, steps ≤ 0.05 rad (reach oracle, local)"
            );
        }
        match (a.kept_in_time, a.lost_in_time_at) {
            (Some(false), Some(l)) => println!(
                "  in time             unavoidable: from the start, within the velocity limits and the tip on target, no clear posture was within reach from t = {l:.3} s (reach oracle, in time)"
            ),
            (Some(true), _) => println!(
                "  in time             a clear posture was within reach at t = {:.3} s from the start, within the velocity limits and the tip on target (reach oracle, in time)",
                a.t
            ),
            _ => {}
        }
        if let Some(l) = a.lost_in_time_within_headroom_at {
            println!(
                "  within headroom     unavoidable within {} of the velocity limits (the escape's share): lost from t = {l:.3} s (reach oracle, in time)",
                assur::control::avoidance::ESCAPE_HEADROOM
            );
        }
    }
    println!(
        "  time in status      regular {:.3} s, damped {:.3} s, singular {:.3} s",
        s.time_in_status.regular, s.time_in_status.damped, s.time_in_status.singular
    );
    let r = &s.time_in_regime;
    println!(
        "  time in regime      tracking {:.3} s, avoiding {:.3} s, task relaxed {:.3} s, damped {:.3} s, collision {:.3} s",
        r.tracking, r.avoiding, r.task_relaxed, r.damped, r.collision
    );
    println!(
        "  steps               {} of dt, {} controller ticks ({} with a collision chain), {} limit events, {} velocity-limited, {:.3} s wall",
        s.steps,
        s.steps + 1,
        s.steps_with_avoidance,
        s.limit_events,
        s.velocity_limited_steps,
        s.wall_time
    );
    for e in &s.expect {
        println!(
            "  expect {:<22} {:<5} expected {}, got {}",
            e.key,
            if e.pass { "pass" } else { "FAIL" },
            e.expected,
            e.actual
        );
    }
}

/// Fans one step out to the progress bar and the logger.
struct Observers<'a>(Vec<&'a mut dyn sim::Observer>);

impl sim::Observer for Observers<'_> {
    fn start(&mut self, scene: &Scene) {
        self.0.iter_mut().for_each(|o| o.start(scene));
    }
    fn step(&mut self, scene: &Scene, v: &sim::StepView<'_>) {
        self.0.iter_mut().for_each(|x| x.step(scene, v));
    }
}

/// A viewer listens at `url` (`rerun+http://host:port/…`): checked with a 3 s TCP connect,
/// since the recording stream would otherwise wait for it without a word.
#[cfg(feature = "rerun")]
fn reachable(url: &str) -> Result<()> {
    use std::net::ToSocketAddrs;
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    let host_port = rest.split('/').next().unwrap_or(rest);
    let timeout = std::time::Duration::from_secs(3);
    let addrs: Vec<_> = host_port
        .to_socket_addrs()
        .with_context(|| format!("--connect {url}: `{host_port}` is not a host:port"))?
        .collect();
    if addrs
        .iter()
        .any(|a| std::net::TcpStream::connect_timeout(a, timeout).is_ok())
    {
        Ok(())
    } else {
        bail!(
            "--connect {url}: no Rerun viewer answers at {host_port} (waited {} s); start one with `rerun`",
            timeout.as_secs()
        )
    }
}

#[cfg(feature = "rerun")]
fn open_logger(args: &LogArgs, scene: &Scene) -> Result<Option<assur::io::log::RerunLogger>> {
    use rerun::sink::{FileSink, FileSinkOptions, GrpcSink};
    if !args.wanted() {
        return Ok(None);
    }
    let app = format!("assur/{}", scene.name);
    let builder = || rerun::RecordingStreamBuilder::new(rerun::ApplicationId::new_or_unknown(app.clone()));
    // The file sink keeps a manifest entry per chunk in memory for the footer it writes at
    // the end: bounded for runs up to FOOTER_MAX_STEPS logged steps; longer runs are written
    // without it (memory flat; `rerun rrd optimize` adds it afterwards).
    let logged = sim::step_count(scene) / args.log_every.max(1);
    let file = |path: &std::path::Path| -> Result<FileSink> {
        let write_footer = logged <= FOOTER_MAX_STEPS;
        if !write_footer {
            eprintln!(
                "note: {logged} logged steps: {} is written without its footer (bounded memory); `rerun rrd optimize` adds it",
                path.display()
            );
        }
        FileSink::with_options(path, FileSinkOptions { write_footer })
            .with_context(|| format!("cannot write {}", path.display()))
    };
    let viewer_url = if args.spawn {
        let port = rerun::spawn(&rerun::SpawnOptions::default())
            .map_err(|e| {
                anyhow::anyhow!(
                    "cannot spawn the Rerun viewer ({e}); install it with `pip install rerun-sdk==0.36.3` so that `rerun` is on PATH"
                )
            })?
            .port;
        Some(format!("rerun+http://127.0.0.1:{port}/proxy"))
    } else if let Some(url) = &args.connect {
        reachable(url)?;
        Some(url.clone())
    } else {
        None
    };
    let rec = match (viewer_url, args.rrd.as_deref()) {
        (Some(url), rrd) => {
            let uri: rerun::external::re_uri::ProxyUri = url
                .parse()
                .map_err(|e| anyhow::anyhow!("cannot connect to the Rerun viewer at {url}: {e}"))?;
            match rrd {
                // Viewer and file at once: two sinks of the same stream.
                Some(path) => builder().set_sinks((GrpcSink::new(uri), file(path)?))?,
                None => builder().set_sinks((GrpcSink::new(uri),))?,
            }
        }
        (None, Some(path)) => builder().set_sinks((file(path)?,))?,
        (None, None) => return Ok(None),
    };
    Ok(Some(assur::io::log::RerunLogger::new(rec, args.log_every)))
}

/// Runs longer than this (logged steps) are recorded without the .rrd footer, whose manifest
/// grows in memory with the run (about 0.2 kB per logged step here).
#[cfg(feature = "rerun")]
const FOOTER_MAX_STEPS: usize = 100_000;

/// Creates (empties) an output file before the work, so that a bad path fails first.
pub(crate) fn check_writable(path: Option<&std::path::Path>) -> Result<()> {
    if let Some(p) = path {
        std::fs::write(p, "").with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

/// Why `scene` is refused under the step cap `max` (`--max-steps`), if it is.
fn too_many_steps(scene: &Scene, max: u64) -> Option<String> {
    (sim::step_count(scene) as u64 > max).then(|| {
        format!(
            "sim.duration / sim.dt is {:e} steps, more than --max-steps {max}",
            scene.duration / scene.dt
        )
    })
}

/// Exit code of `run`: 0 when every expectation held and no link went inside an obstacle
/// (unless the scene expects `status = "collision"`), else 1.
fn run_scene(
    path: &std::path::Path,
    (json, witness): (Option<&std::path::Path>, Option<&std::path::Path>),
    quiet: bool,
    method: Option<Method>,
    max_steps: u64,
    log: &LogArgs,
) -> Result<i32> {
    let mut scene = scene::load(path)?;
    if let Some(m) = method {
        scene.params.method = m;
    }
    if log.log_every == 0 {
        bail!("--log-every must be at least 1");
    }
    if let Some(why) = too_many_steps(&scene, max_steps) {
        bail!("{}: {why}; raise it to run this scene", path.display());
    }
    let steps = sim::step_count(&scene);
    // Output paths are checked before the run, not after it.
    check_writable(json.filter(|j| *j != std::path::Path::new("-")))?;
    check_writable(witness)?;
    let show = !quiet && steps >= 2000 && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut progress = Progress(indicatif::ProgressBar::new(steps as u64 + 1));
    progress.0.set_style(
        indicatif::ProgressStyle::with_template("[{bar:40}] {percent:>3}%  t = {msg} s")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    #[cfg(feature = "rerun")]
    let mut logger = open_logger(log, &scene)?;
    #[cfg(not(feature = "rerun"))]
    if log.wanted() {
        bail!(
            "this assur was built without the `rerun` feature: --rrd, --spawn and --connect are unavailable"
        );
    }
    let mut observers = Observers(Vec::new());
    let mut warnings = Warnings(0);
    if !quiet {
        observers.0.push(&mut warnings);
    }
    if show {
        observers.0.push(&mut progress);
    }
    #[cfg(feature = "rerun")]
    if let Some(l) = logger.as_mut() {
        observers.0.push(l);
    }
    let summary = sim::run(&scene, Some(&mut observers))?;
    drop(observers);
    if warnings.0 > 20 {
        eprintln!("warning: {} more warnings", warnings.0 - 20);
    }
    progress.0.finish_and_clear();
    #[cfg(feature = "rerun")]
    if let Some(mut l) = logger {
        l.log_witness(&scene, &summary)?;
        let n = l.finish()?;
        if !quiet {
            eprintln!("logged {n} steps to Rerun");
        }
    }
    if !quiet {
        print_summary(&summary);
    }
    if let Some(j) = json {
        let text = serde_json::to_string(&summary)?;
        if j == std::path::Path::new("-") {
            println!("{text}");
        } else {
            std::fs::write(j, text + "\n").with_context(|| format!("cannot write {}", j.display()))?;
        }
    }
    if let Some(w) = witness {
        write_witness(w, &scene, &summary)?;
    }
    Ok(i32::from(!assur::suite::passed(&scene, &summary)))
}

/// Writes the verdict in time's witness of `summary` to `path` as CSV (`t`, then the joints
/// by name); with no witness, the header alone, and stderr says why (no violation, one
/// unavoidable at its instant or in time, or not judged in time).
fn write_witness(path: &std::path::Path, scene: &sim::Scene, summary: &sim::Summary) -> Result<()> {
    let mut text = String::from("t");
    for j in &scene.robot.joints {
        text.push(',');
        text.push_str(&j.name);
    }
    text.push('\n');
    match &summary.avoidability {
        Some(a) if !a.witness.is_empty() => {
            for (t, q) in &a.witness {
                text.push_str(&format!("{t}"));
                for x in q {
                    text.push_str(&format!(",{x}"));
                }
                text.push('\n');
            }
        }
        a => {
            let why = match a {
                None => "the run has no violation to judge",
                Some(a) if !a.avoidable => "the violation was unavoidable at its instant",
                Some(a) if a.kept_in_time == Some(false) => "the violation was unavoidable in time",
                Some(_) => {
                    "the verdict in time did not judge the violation (it follows one free direction, from a start on the target)"
                }
            };
            eprintln!("no witness in {} (the header only): {why}", path.display());
        }
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn run(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Fk { chain, q, json } => fk(&chain, &q, json).map(|_| 0),
        Command::Analyze { seed, json } => analyze(&seed, json).map(|_| 0),
        Command::Run {
            scene,
            json,
            quiet,
            method,
            max_steps,
            witness,
            log,
        } => run_scene(
            &scene,
            (json.as_deref(), witness.as_deref()),
            quiet,
            method,
            max_steps,
            &log,
        ),
        Command::Check(args) => check::check(&args),
        Command::Sweep(args) => sweep::sweep(&args).map(|_| 0),
    }
}

/// Runs the CLI and returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            2
        }
    }
}
