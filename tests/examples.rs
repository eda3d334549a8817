//! Each example's situation, run, and what the README says it shows asserted.

#[allow(dead_code)]
#[path = "../examples/embed_loop.rs"]
mod embed_loop;

use assur::Regime;

/// `embed_loop`: the safety verdict is consistent (the regime says `collision` exactly when
/// the clearance is negative), and, as the README says, the look-ahead escape swings the arm
/// out of the falling ball's way: the elbow never comes below the safety distance (0.05 m)
/// by more than 1 mm, the hand holds its pose to 1e-3 m, and the escape is what does it (the
/// ticks escape, no chain is needed).
#[test]
fn embed_loop_prints_the_verdict_the_readme_describes() {
    let mut samples = Vec::new();
    let ticks = embed_loop::simulate(1, |s| samples.push(*s)).unwrap();
    assert_eq!(ticks.len(), 4000);
    assert_eq!(samples.len(), 4000);
    for s in &samples {
        let inside = s.clearance.is_some_and(|c| c < 0.0);
        assert_eq!(inside, s.regime == Regime::Collision, "t = {}: {s:?}", s.t);
    }
    let nearest = samples
        .iter()
        .filter_map(|s| s.clearance)
        .fold(f64::INFINITY, f64::min);
    assert!(nearest >= 0.05 - 1e-3, "the elbow came to {nearest} m");
    let worst = samples.iter().map(|s| s.tracking).fold(0.0, f64::max);
    assert!(worst <= 1e-3, "the hand went {worst} m off");
    let escaping = samples.iter().filter(|s| s.escape.is_some()).count();
    assert!(escaping > 1000, "{escaping} ticks escaped");
    assert!(
        samples
            .iter()
            .all(|s| s.escape.is_none() || s.regime != Regime::Tracking),
        "an escaping tick says `tracking`"
    );
}
