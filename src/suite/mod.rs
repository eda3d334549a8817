//! Scene suites, the way CI runs them: the scene files of folders in one sorted list,
//! deterministic shards of it, the scenes run in parallel, and what a CI system reads of the
//! results ([`junit`] XML, an HTML [`report`] with a plot per scene drawn from a
//! [`series::Series`] of the run).
//!
//! Every scene is loaded and run on its own worker; results come back in the list's order
//! whatever the number of workers, and a run does not depend on the worker it ran on, so
//! `--jobs 1` and `--jobs N` give the same summaries.

pub mod junit;
pub mod report;
pub mod series;

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Instant;

use rayon::prelude::*;
use thiserror::Error;

use crate::io::scene::{self, Scene};
use crate::sim::{self, RunStatus, Summary};
use series::Series;

/// Why a suite cannot be run or written.
#[derive(Debug, Error)]
pub enum SuiteError {
    /// `--shard` is not `K/N` with 1 ≤ K ≤ N.
    #[error("--shard {text}: {reason}")]
    Shard {
        /// The text given.
        text: String,
        /// What is wrong with it.
        reason: String,
    },
    /// `--jobs 0`.
    #[error("--jobs must be at least 1")]
    Jobs,
    /// A path given is neither a file nor a folder.
    #[error("{0}: no such file or folder")]
    Missing(PathBuf),
    /// A folder could not be listed.
    #[error("cannot read folder {path}: {source}")]
    Folder {
        /// The folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A folder given holds no `*.toml`.
    #[error("{0}: the folder holds no scene files (*.toml)")]
    Empty(PathBuf),
    /// The worker pool could not be started.
    #[error("cannot start {jobs} workers: {message}")]
    Pool {
        /// Workers asked for.
        jobs: usize,
        /// Why not.
        message: String,
    },
    /// The JUnit document could not be written.
    #[error("cannot write the JUnit XML: {0}")]
    Junit(String),
    /// A plot of the report could not be drawn.
    #[error("cannot draw the plot of {scene}: {message}")]
    Plot {
        /// The scene.
        scene: String,
        /// Why.
        message: String,
    },
}

/// The `K`-th of `N` deterministic slices of a sorted scene list (`--shard K/N`): the scenes
/// at indices `K − 1`, `K − 1 + N`, `K − 1 + 2N`, … Round robin rather than blocks, so that a
/// folder of long scenes is spread over the shards; the `N` shards cover the list once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// K, from 1.
    pub index: usize,
    /// N, at least 1.
    pub count: usize,
}

impl FromStr for Shard {
    type Err = SuiteError;

    fn from_str(text: &str) -> Result<Self, SuiteError> {
        let err = |reason: &str| SuiteError::Shard {
            text: text.to_string(),
            reason: reason.to_string(),
        };
        let (k, n) = text.split_once('/').ok_or_else(|| err("not K/N (e.g. 2/4)"))?;
        let k: usize = k.trim().parse().map_err(|_| err("K is not a whole number"))?;
        let n: usize = n.trim().parse().map_err(|_| err("N is not a whole number"))?;
        if n == 0 {
            return Err(err("N must be at least 1"));
        }
        if k == 0 || k > n {
            return Err(err(&format!("K must be between 1 and N = {n}")));
        }
        Ok(Shard { index: k, count: n })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// This shard's items of `all`, in their order.
    pub fn select<T: Clone>(&self, all: &[T]) -> Vec<T> {
        all.iter()
            .skip(self.index - 1)
            .step_by(self.count)
            .cloned()
            .collect()
    }
}

/// The scene files of `paths` (files, or folders of `*.toml`, not recursive), sorted and
/// without repeats: the list a shard slices.
pub fn collect(paths: &[PathBuf]) -> Result<Vec<PathBuf>, SuiteError> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let entries = std::fs::read_dir(p).map_err(|source| SuiteError::Folder {
                path: p.clone(),
                source,
            })?;
            let before = out.len();
            out.extend(
                entries
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "toml")),
            );
            if out.len() == before {
                return Err(SuiteError::Empty(p.clone()));
            }
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            return Err(SuiteError::Missing(p.clone()));
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// Whether a run counts as passed: every expectation held, and no collision unless the
/// scene expects one.
pub fn passed(scene: &Scene, s: &Summary) -> bool {
    s.passed() && !unexpected_collision(scene, s)
}

/// A link went inside an obstacle and the scene does not expect `status = "collision"`.
pub fn unexpected_collision(scene: &Scene, s: &Summary) -> bool {
    s.status == RunStatus::Collision && scene.expect.status != Some(RunStatus::Collision)
}

/// The run's status as tables show it: with the reachability oracle's word on a violation,
/// `safety_violated (avoidable)` or `(unavoidable)`.
pub fn status_text(s: &Summary) -> String {
    match &s.avoidability {
        Some(a) if a.avoidable => format!("{} (avoidable)", s.status.as_str()),
        Some(_) => format!("{} (unavoidable)", s.status.as_str()),
        None => s.status.as_str().to_string(),
    }
}

/// A scene that ran.
#[derive(Clone, Debug)]
pub struct Ran {
    /// The run's summary, expectations judged.
    pub summary: Summary,
    /// Whether it passed ([`passed`]).
    pub passed: bool,
    /// Whether it collided without the scene expecting it.
    pub unexpected_collision: bool,
    /// The scene's safety distance (m), drawn on the plot.
    pub safety_distance: f64,
    /// Clearance and tracking errors over time.
    pub series: Series,
}

/// What became of one scene of a suite.
#[derive(Clone, Debug)]
pub enum Outcome {
    /// It ran (and passed or failed).
    Ran(Box<Ran>),
    /// It could not be loaded or run: the error and its causes, one line.
    Error(String),
}

/// One scene of a suite, with where it came from.
#[derive(Clone, Debug)]
pub struct SceneResult {
    /// The scene file.
    pub path: PathBuf,
    /// The file's stem, the scene's name in tables.
    pub name: String,
    /// The folder of the file, as given (a JUnit test suite, a column of the report).
    pub folder: String,
    /// Load and run time (s).
    pub seconds: f64,
    /// What happened.
    pub outcome: Outcome,
}

/// A scene's verdict: the exit code's terms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verdict {
    /// Could not load or run (exit 2).
    Error,
    /// Ran and failed an expectation or collided unexpectedly (exit 1).
    Fail,
    /// Ran and passed.
    Pass,
}

impl Verdict {
    /// `ERROR`, `FAIL` or `PASS`.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Error => "ERROR",
            Verdict::Fail => "FAIL",
            Verdict::Pass => "PASS",
        }
    }
}

impl SceneResult {
    /// Pass, fail or error.
    pub fn verdict(&self) -> Verdict {
        match &self.outcome {
            Outcome::Error(_) => Verdict::Error,
            Outcome::Ran(r) if r.passed => Verdict::Pass,
            Outcome::Ran(_) => Verdict::Fail,
        }
    }
}

/// The exit code of a suite: 2 if a scene could not run, else 1 if one failed, else 0.
pub fn exit_code(results: &[SceneResult]) -> i32 {
    match results.iter().map(SceneResult::verdict).min() {
        Some(Verdict::Error) => 2,
        Some(Verdict::Fail) => 1,
        _ => 0,
    }
}

/// Loads and runs one scene, refusing one of more than `max_steps` steps.
pub fn run_one(path: &Path, max_steps: u64) -> SceneResult {
    let started = Instant::now();
    let outcome = match scene::load(path) {
        Err(e) => Outcome::Error(chain(&e)),
        Ok(s) if sim::step_count(&s) as u64 > max_steps => Outcome::Error(format!(
            "sim.duration / sim.dt is {:e} steps, more than {max_steps} (run it with assur run --max-steps)",
            s.duration / s.dt
        )),
        Ok(s) => {
            let mut series = Series::default();
            match sim::run(&s, Some(&mut series)) {
                Err(e) => Outcome::Error(chain(&e)),
                Ok(summary) => Outcome::Ran(Box::new(Ran {
                    passed: passed(&s, &summary),
                    unexpected_collision: unexpected_collision(&s, &summary),
                    safety_distance: s.params.avoidance.safety_distance,
                    summary,
                    series,
                })),
            }
        }
    };
    SceneResult {
        name: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        folder: path
            .parent()
            .map(|p| p.display().to_string())
            .filter(|p| !p.is_empty())
            .unwrap_or_else(|| ".".into()),
        path: path.to_path_buf(),
        seconds: started.elapsed().as_secs_f64(),
        outcome,
    }
}

/// Runs `files` on `jobs` workers and returns their results in the order of `files`;
/// `done` hears of every scene as it finishes (a progress bar), from the worker's thread.
pub fn run_all(
    files: &[PathBuf],
    jobs: usize,
    max_steps: u64,
    done: &(dyn Fn(&SceneResult) + Sync),
) -> Result<Vec<SceneResult>, SuiteError> {
    if jobs == 0 {
        return Err(SuiteError::Jobs);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| SuiteError::Pool {
            jobs,
            message: e.to_string(),
        })?;
    Ok(pool.install(|| {
        files
            .par_iter()
            // One scene per piece of work: scenes differ in length by 100×, and rayon's
            // default split of a short list would leave a worker idle behind a long one.
            .with_max_len(1)
            .map(|f| {
                let r = run_one(f, max_steps);
                done(&r);
                r
            })
            .collect()
    }))
}

/// An error and its causes on one line, as the CLI prints them.
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let c_text = c.to_string();
        // thiserror's `#[error("…: {0}")]` already holds its source's text.
        if !text.ends_with(&c_text) {
            text = format!("{text}: {c_text}");
        }
        cause = c.source();
    }
    text
}
