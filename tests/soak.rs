//! Long periodic tasks: the self-motion stays bounded (the rest objective, issue 9 item 9).

mod common;

use assur::io::scene;
use assur::sim::{self, Observer, RunStatus, StepView};
use common::crate_path;

/// The posture at the start of every turn.
struct Turns {
    every: usize,
    postures: Vec<Vec<f64>>,
}

impl Observer for Turns {
    fn step(&mut self, _scene: &scene::Scene, view: &StepView<'_>) {
        if view.step.is_multiple_of(self.every) {
            self.postures.push(view.q.to_vec());
        }
    }
}

fn largest_change(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Per turn of the 100-turn circle: (the posture change over the last 50 turns, over the
/// last turn), with the scene's rest gain or the one given.
fn drift(rest_gain: Option<f64>) -> (f64, f64, RunStatus) {
    let mut s = scene::load(crate_path("scenes/p6r_circle_100_turns.toml")).unwrap();
    if let Some(g) = rest_gain {
        s.params.rest_gain = g;
    }
    let every = (2.0 / s.dt).round() as usize; // one turn every 2 s
    let mut turns = Turns {
        every,
        postures: Vec::new(),
    };
    let summary = sim::run(&s, Some(&mut turns)).unwrap();
    let p = &turns.postures;
    assert!(p.len() >= 100, "{} turns recorded", p.len());
    let last = p.len() - 1;
    (
        largest_change(&p[last], &p[last - 50]),
        largest_change(&p[last], &p[last - 1]),
        summary.status,
    )
}

#[test]
fn a_hundred_turns_of_a_circle_leave_the_joints_on_a_closed_path() {
    let (fifty, one, status) = drift(None);
    assert_eq!(status, RunStatus::Completed);
    // With the rest objective the posture returns to the same place every turn.
    assert!(fifty < 1e-6, "drift over the last 50 turns: {fifty:e} rad");
    assert!(one < 1e-6, "drift over the last turn: {one:e} rad");
    // Without it the self-motion drifts (the 0.71 rad of the issue on its own scene).
    let (fifty_off, _, status_off) = drift(Some(0.0));
    assert_eq!(status_off, RunStatus::Completed);
    assert!(
        fifty_off > 1e3 * fifty.max(1e-9),
        "without the rest objective: {fifty_off:e} rad"
    );
    eprintln!(
        "drift over the last 50 turns: {fifty:e} rad with the rest objective, {fifty_off:e} rad without"
    );
}

/// Resident memory of this process (kB), from /proc (Linux).
fn resident_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Memory at the first and at the last tenth of a run, and whether every rate was finite.
struct Soak {
    steps: usize,
    early: Option<u64>,
    late: Option<u64>,
    finite: bool,
}

impl Observer for Soak {
    fn step(&mut self, _scene: &scene::Scene, view: &StepView<'_>) {
        self.finite &= view.qdot.iter().all(|v| v.is_finite());
        if view.step == self.steps / 10 {
            self.early = resident_kb();
        }
        if view.step + 1 == self.steps {
            self.late = resident_kb();
        }
    }
}

/// 10⁶ steps of a periodic task beside the plane (1000 turns, 2000 s): memory flat and
/// outputs finite. Ignored by default (about 20 s): `cargo test --release --test soak --
/// --ignored --nocapture`.
#[test]
#[ignore]
fn a_million_steps_keep_memory_flat_and_outputs_finite() {
    let mut s = scene::load(crate_path("scenes/p6r_circle_100_turns.toml")).unwrap();
    s.duration = 2000.0;
    if let assur::control::task::Trajectory::Circle(c) = &mut s.trajectory {
        c.turns = 1000.0;
        c.duration = 2000.0;
    }
    let steps = sim::step_count(&s);
    assert_eq!(steps, 1_000_000);
    let mut soak = Soak {
        steps,
        early: None,
        late: None,
        finite: true,
    };
    let started = std::time::Instant::now();
    let summary = sim::run(&s, Some(&mut soak)).unwrap();
    let (early, late) = (soak.early.unwrap(), soak.late.unwrap());
    eprintln!(
        "10⁶ steps in {:.1} s: resident {early} kB at 10 %, {late} kB at the end; status {:?}, min clearance {:?}, max error {:e} m",
        started.elapsed().as_secs_f64(),
        summary.status,
        summary.min_clearance,
        summary.max_position_error
    );
    assert!(soak.finite);
    assert!(late <= early + 1024, "memory grew from {early} kB to {late} kB");
    assert_eq!(summary.status, RunStatus::Completed);
}
