//! Every scene's summary, with each method, equals a recorded one to 1e-9: numbers to 1e-9
//! absolute (or relative, above 1), names, statuses, counts and expectation verdicts exactly.
//! The printed `actual` of an expectation is a rounded number and is compared as a number.
//!
//! The time of the smallest clearance is an argmin: where the damper holds a link at its
//! distance for many steps, round-off picks another step of the plateau. A different time
//! is accepted only if the run's clearance at the recorded time equals the minimum to 1e-9.

mod common;

use assur::Method;
use assur::io::scene;
use assur::sim;
use common::{Clearances, crate_path};
use serde_json::Value;

fn close(path: &str, a: &Value, b: &Value, bad: &mut Vec<String>) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap_or(f64::NAN), y.as_f64().unwrap_or(f64::NAN));
            let within = (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0);
            if !within {
                bad.push(format!("{path}: {x:e} vs {y:e}"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            let kx: Vec<_> = x.keys().collect();
            let ky: Vec<_> = y.keys().collect();
            if kx != ky {
                bad.push(format!("{path}: keys {kx:?} vs {ky:?}"));
                return;
            }
            for (k, v) in x {
                if k == "actual" {
                    let num = |v: &Value| v.as_str().and_then(|s| s.parse::<f64>().ok());
                    match (num(v), num(&y[k])) {
                        (Some(p), Some(q)) if (p - q).abs() <= 1e-9 * p.abs().max(1.0) || p == q => {}
                        (Some(p), Some(q)) if (p - q).abs() < 1e-9 => {}
                        (None, None) if v == &y[k] => {}
                        _ => bad.push(format!("{path}.actual: {v} vs {}", y[k])),
                    }
                    continue;
                }
                close(&format!("{path}.{k}"), v, &y[k], bad);
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                close(&format!("{path}[{i}]"), p, q, bad);
            }
        }
        _ if a == b => {}
        _ => bad.push(format!("{path}: {a} vs {b}")),
    }
}

/// Runs `file` with `method` and compares its summary with `old` (keys in `skip` left out of
/// both); the differences, less those of an argmin on a plateau.
fn compare(file: &str, method: &str, old: &Value, skip: &[&str], bad: &mut Vec<String>) -> Value {
    let mut s = scene::load(crate_path(&format!("scenes/{file}"))).unwrap();
    s.params.method = serde_json::from_value::<Method>(Value::String(method.to_string())).unwrap();
    let mut seen = Clearances(Vec::new(), Vec::new());
    let mut new = serde_json::to_value(sim::run(&s, Some(&mut seen)).unwrap()).unwrap();
    new.as_object_mut().unwrap().remove("wall_time");
    let recorded = new.clone();
    let mut old = old.clone();
    for k in skip {
        new.as_object_mut().unwrap().remove(*k);
        old.as_object_mut().unwrap().remove(*k);
    }
    let path = format!("{file}/{method}");
    let mut diffs = Vec::new();
    close(&path, &new, &old, &mut diffs);
    // The time of a minimum on a plateau (the same clearance to 1e-9 at the old time) is no
    // figure of the run: round-off may move the argmin along it.
    let plateau = |d: &String| {
        [("min_clearance", &seen.0), ("min_self_clearance", &seen.1)]
            .iter()
            .any(|(key, series)| {
                let old_t = old[format!("{key}_at")]["t"].as_f64().unwrap_or(f64::NAN);
                let min = new[*key].as_f64().unwrap_or(f64::NAN);
                d.starts_with(&format!("{path}.{key}_at.t:"))
                    && series
                        .iter()
                        .any(|&(t, c)| (t - old_t).abs() < 1e-12 && (c - min).abs() <= 1e-9)
            })
    };
    bad.extend(diffs.into_iter().filter(|d| !plateau(d)));
    recorded
}

/// The figures of every scene with every method, recorded when avoidance took its present
/// form (authority selection, binding chains, guards and the prioritised solve, the run
/// statuses of DESIGN §4). `ASSUR_RECORD_SUMMARIES=1` rewrites the file after a deliberate
/// change; the commit says why.
const FIXTURE: &str = "tests/fixtures/summaries_avoidance.json";

#[test]
fn every_scene_summary_is_unchanged_to_1e_9() {
    let text = std::fs::read_to_string(crate_path(FIXTURE)).unwrap_or_else(|_| "{}".into());
    let record = std::env::var_os("ASSUR_RECORD_SUMMARIES").is_some();
    let recorded: Value = if record {
        let old = std::fs::read_to_string(crate_path("tests/fixtures/summaries_73b56a0.json")).unwrap();
        serde_json::from_str(&old).unwrap()
    } else {
        serde_json::from_str(&text).unwrap()
    };
    let mut bad = Vec::new();
    let mut fresh = serde_json::Map::new();
    let mut compared = 0;
    for (file, by_method) in recorded.as_object().unwrap() {
        let mut methods = serde_json::Map::new();
        for (method, old) in by_method.as_object().unwrap() {
            let mut ignore = Vec::new();
            let new = compare(file, method, old, &[], &mut ignore);
            methods.insert(method.clone(), new);
            compared += 1;
            if !record {
                bad.extend(ignore);
            }
        }
        fresh.insert(file.clone(), Value::Object(methods));
    }
    if record {
        let text = serde_json::to_string_pretty(&Value::Object(fresh)).unwrap();
        std::fs::write(crate_path(FIXTURE), text + "\n").unwrap();
    }
    assert_eq!(compared, 27, "nine scenes × three methods");
    assert!(bad.is_empty(), "{} differences:\n{}", bad.len(), bad.join("\n"));
}

/// The baselines (pseudo-inverse, gradient projection) take no guards and keep the old
/// selection: their figures equal those recorded at 73b56a0 (before the loop was rebuilt on
/// the controller), all but the run status and its expectation verdicts, which the statuses of
/// DESIGN §4 now judge (a run that went inside an obstacle says `collision`).
#[test]
fn the_baselines_keep_their_figures_since_73b56a0() {
    let text = std::fs::read_to_string(crate_path("tests/fixtures/summaries_73b56a0.json")).unwrap();
    let recorded: Value = serde_json::from_str(&text).unwrap();
    let skip = [
        "status",
        "expect",
        "collision",
        "time_in_regime",
        "max_task_residual",
        // Measured since (self-collision); the baselines' motion does not depend on it.
        "min_self_clearance",
        "min_self_clearance_at",
        // The reachability oracle's verdict, added since.
        "avoidability",
    ];
    let mut bad = Vec::new();
    let mut compared = 0;
    for (file, by_method) in recorded.as_object().unwrap() {
        for (method, old) in by_method.as_object().unwrap() {
            if method != "annihilator" {
                compare(file, method, old, &skip, &mut bad);
                compared += 1;
            }
        }
    }
    assert_eq!(compared, 18, "nine scenes × two baselines");
    assert!(bad.is_empty(), "{} differences:\n{}", bad.len(), bad.join("\n"));
}
