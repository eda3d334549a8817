//! `assur check`: a suite of scenes, in parallel and sharded, as a table, JUnit XML and an
//! HTML report.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use assur::sim;
use assur::suite::{self, Outcome, SceneResult, Shard};

/// Options of `assur check`.
#[derive(clap::Args)]
pub struct CheckArgs {
    /// Scene files or folders of *.toml.
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    /// Scenes run at once (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only the K-th of N round-robin slices of the sorted scene list, as K/N (a CI
    /// matrix of N machines covers the suite once).
    #[arg(long)]
    shard: Option<String>,
    /// Write JUnit XML here: a <testsuite> per folder, a <testcase> per scene.
    #[arg(long)]
    junit: Option<PathBuf>,
    /// Write a self-contained HTML report here: a sortable table and a plot per scene.
    #[arg(long)]
    report: Option<PathBuf>,
}

/// The expectation keys the table shows, in its columns' order.
const KEYS: [&str; 8] = [
    "min_clearance",
    "min_self_clearance",
    "max_position_error",
    "max_orientation_error",
    "no_singularity",
    "completes",
    "status",
    "avoidable",
];

/// Exit code of `check`: 0 all pass, 1 an expectation failed or a run collided unexpectedly,
/// 2 a scene could not run. Every flag and output path is checked before the first scene runs.
pub fn check(args: &CheckArgs) -> Result<i32> {
    let jobs = match args.jobs {
        Some(0) => bail!("--jobs must be at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let shard: Option<Shard> = args.shard.as_deref().map(str::parse).transpose()?;
    for (flag, path) in [("--junit", &args.junit), ("--report", &args.report)] {
        if let Some(p) = path {
            super::check_writable(Some(p)).with_context(|| flag.to_string())?;
        }
    }
    let all = suite::collect(&args.paths)?;
    let files = shard.map_or_else(|| all.clone(), |s| s.select(&all));

    let bar = progress(files.len());
    let results = suite::run_all(&files, jobs, sim::DEFAULT_MAX_STEPS, &|r| {
        if let Some(b) = &bar {
            b.set_message(r.name.clone());
            b.inc(1);
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }

    println!("{}", table(&results));
    let code = suite::exit_code(&results);
    let of = match shard {
        Some(s) => format!(" (shard {s} of {} scenes)", all.len()),
        None => String::new(),
    };
    println!(
        "{} scenes{of}, {}",
        results.len(),
        match code {
            0 => "all expectations hold",
            1 => "some expectations FAIL",
            _ => "some scenes could not run",
        }
    );
    let title = format!(
        "assur check {}",
        args.paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" ")
    );
    if let Some(p) = &args.junit {
        let xml = suite::junit::document(&title, &results)?;
        std::fs::write(p, xml).with_context(|| format!("cannot write {}", p.display()))?;
    }
    if let Some(p) = &args.report {
        let page = suite::report::html(&title, &results)?;
        std::fs::write(p, page).with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(code)
}

/// A one-line bar on a terminal for more than one scene; none otherwise.
fn progress(n: usize) -> Option<indicatif::ProgressBar> {
    if n < 2 || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        return None;
    }
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("[{bar:40}] {pos}/{len} scenes  {elapsed}  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    Some(bar)
}

fn table(results: &[SceneResult]) -> comfy_table::Table {
    let mut table = comfy_table::Table::new();
    table.load_preset(comfy_table::presets::ASCII_MARKDOWN);
    table.set_header(
        ["scene", "run status"]
            .into_iter()
            .chain(KEYS.map(|k| if k == "status" { "expected status" } else { k })),
    );
    for r in results {
        match &r.outcome {
            Outcome::Error(e) => {
                table.add_row([r.name.clone(), format!("error: {e}")]);
            }
            Outcome::Ran(ran) => {
                let s = &ran.summary;
                let cell = |k: &str| {
                    s.expect
                        .iter()
                        .find(|e| e.key == k)
                        .map(|e| format!("{} {}", if e.pass { "ok" } else { "FAIL" }, e.actual))
                        .unwrap_or_else(|| "-".into())
                };
                let status = suite::status_text(s);
                let status = if ran.unexpected_collision {
                    format!("{status} FAIL")
                } else {
                    status
                };
                table.add_row([r.name.clone(), status].into_iter().chain(KEYS.map(cell)));
            }
        }
    }
    table
}
