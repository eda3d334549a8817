//! Command-line front end: argument parsing, human and JSON output, exit codes.
//!
//! Exit codes: 0 success, 2 bad input (one line on stderr naming what is wrong).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use serde::Serialize;

use assur::robot::Robot;
use assur::screw::Pose;
use assur::urdf::{self, LoadOptions};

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
}

impl ChainArgs {
    fn load(&self) -> Result<Robot> {
        let options = LoadOptions {
            base: self.base.clone(),
            tip: self.tip.clone(),
            package_paths: self.package_paths.clone(),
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
                    let id = assur::robot::LinkId(i);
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

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Fk { chain, q, json } => fk(&chain, &q, json),
    }
}

/// Runs the CLI and returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => 0,
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            2
        }
    }
}
