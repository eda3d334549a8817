//! Each example's situation, run, and what the README says it shows asserted.

#[allow(dead_code)]
#[path = "../examples/embed_loop.rs"]
mod embed_loop;

use assur::Regime;

/// `embed_loop`: the safety verdict is consistent (the regime says `collision` exactly when
/// the clearance is negative), and, as the README says, the first-order avoidance gives up
/// the task (regime `task_relaxed` from t ≈ 1.2 s, the hand over 0.1 m off) and still lets
/// the ball reach the elbow (regime `collision` from t ≈ 2.1 s).
#[test]
fn embed_loop_prints_the_verdict_the_readme_describes() {
    let mut samples = Vec::new();
    let ticks = embed_loop::simulate(10, |s| samples.push(*s)).unwrap();
    assert_eq!(ticks.len(), 4000);
    assert_eq!(samples.len(), 400);
    for s in &samples {
        let inside = s.clearance.is_some_and(|c| c < 0.0);
        assert_eq!(inside, s.regime == Regime::Collision, "t = {}: {s:?}", s.t);
    }
    let first = |regime: fn(&Regime) -> bool| samples.iter().find(|s| regime(&s.regime)).map(|s| s.t);
    let relaxed = first(|r| matches!(r, Regime::TaskRelaxed { .. }));
    assert!(
        relaxed.is_some_and(|t| (1.0..1.5).contains(&t)),
        "task relaxed first at {relaxed:?}"
    );
    let collision = first(|r| *r == Regime::Collision);
    assert!(
        collision.is_some_and(|t| (1.9..2.4).contains(&t)),
        "first collision at {collision:?}"
    );
    let worst = samples.iter().map(|s| s.tracking).fold(0.0, f64::max);
    assert!(worst > 0.1, "the hand stayed within {worst} m");
}
