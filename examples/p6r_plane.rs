//! The seed's scene through the library API, recorded to `p6r_plane.rrd`:
//! `cargo run --release --example p6r_plane` then `rerun p6r_plane.rrd`.

#[path = "support/exit.rs"]
mod exit;

use assur::io::log::RerunLogger;
use assur::io::scene;
use assur::sim;

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/p6r_plane.toml");
    let scene = scene::load(&path)?;
    let rec = rerun::RecordingStreamBuilder::new("assur_p6r_plane").save("p6r_plane.rrd")?;
    let mut logger = RerunLogger::new(rec, 1);
    let summary = sim::run(&scene, Some(&mut logger))?;
    let steps = logger.finish()?;
    println!(
        "{}: {}, min clearance {:.4} m, max tracking error {:.2e} m; {steps} steps in p6r_plane.rrd",
        summary.scene,
        summary.status.as_str(),
        summary.min_clearance.unwrap_or(f64::NAN),
        summary.max_position_error
    );
    for e in &summary.expect {
        println!(
            "  {} {}: expected {}, got {}",
            if e.pass { "ok  " } else { "FAIL" },
            e.key,
            e.expected,
            e.actual
        );
    }
    Ok(())
}

/// Errors as one line and exit code 2 (`support/exit.rs`).
fn main() -> std::process::ExitCode {
    exit::report(run(), |e| e)
}
