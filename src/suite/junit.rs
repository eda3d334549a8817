//! A suite's results as JUnit XML (quick-junit), the format CI systems and test-report tools
//! read: one `<testsuite>` per folder, one `<testcase>` per scene with its load-and-run time,
//! a `<failure>` naming each failed expectation's expected and measured value (and an
//! unexpected collision), an `<error>` for a scene that could not load or run, and the
//! summary's key figures as the test case's `<properties>`.

use std::time::Duration;

use quick_junit::{NonSuccessKind, Property, Report, TestCase, TestCaseStatus, TestSuite};

use super::{Outcome, Ran, SceneResult, SuiteError};

/// The JUnit document of `results` (in their order; folders in order of first appearance).
pub fn document(name: &str, results: &[SceneResult]) -> Result<String, SuiteError> {
    let mut report = Report::new(name);
    let mut suites: Vec<TestSuite> = Vec::new();
    for r in results {
        if suites.last().is_none_or(|s| s.name.as_str() != r.folder) {
            suites.push(TestSuite::new(r.folder.as_str()));
        }
        let suite = suites.last_mut().expect("pushed above");
        suite.add_test_case(case(r));
        suite.time = Some(suite.time.unwrap_or_default() + Duration::from_secs_f64(r.seconds));
    }
    report.add_test_suites(suites);
    report.to_string().map_err(|e| SuiteError::Junit(e.to_string()))
}

fn case(r: &SceneResult) -> TestCase {
    let status = match &r.outcome {
        Outcome::Error(e) => {
            let mut s = TestCaseStatus::non_success(NonSuccessKind::Error);
            s.set_message(e.as_str()).set_type("scene error");
            s
        }
        Outcome::Ran(ran) => failure(ran).unwrap_or_else(TestCaseStatus::success),
    };
    let mut c = TestCase::new(r.name.as_str(), status);
    c.set_classname(r.folder.as_str())
        .set_time(Duration::from_secs_f64(r.seconds));
    if let Outcome::Ran(ran) = &r.outcome {
        c.add_properties(properties(ran));
    }
    c
}

/// The `<failure>` of a run that did not pass: one line per failed expectation.
fn failure(ran: &Ran) -> Option<TestCaseStatus> {
    let s = &ran.summary;
    let mut lines: Vec<String> = s
        .expect
        .iter()
        .filter(|e| !e.pass)
        .map(|e| format!("{}: expected {}, measured {}", e.key, e.expected, e.actual))
        .collect();
    if ran.unexpected_collision {
        lines.push(match &s.collision {
            Some(c) => format!(
                "collision: {} {:.4} m inside {} at t = {:.3} s (the scene does not expect one)",
                c.link, c.depth, c.obstacle, c.t
            ),
            None => "collision (the scene does not expect one)".into(),
        });
    }
    if lines.is_empty() {
        return None;
    }
    let mut status = TestCaseStatus::non_success(NonSuccessKind::Failure);
    status
        .set_message(lines.join("; "))
        .set_type(if ran.unexpected_collision && lines.len() == 1 {
            "collision"
        } else {
            "expectation"
        })
        .set_description(lines.join("\n"));
    Some(status)
}

fn properties(ran: &Ran) -> Vec<Property> {
    let s = &ran.summary;
    let num = |x: f64| format!("{x:e}");
    let mut p = vec![
        Property::new("status", s.status.as_str()),
        Property::new("method", s.method.as_str()),
    ];
    if let Some(c) = s.min_clearance {
        p.push(Property::new("min_clearance", num(c)));
    }
    if let Some(at) = &s.min_clearance_at {
        p.push(Property::new(
            "min_clearance_at",
            format!("{}–{} at t = {} s", at.link, at.obstacle, at.t),
        ));
    }
    if let Some(c) = s.min_self_clearance {
        p.push(Property::new("min_self_clearance", num(c)));
    }
    let r = &s.time_in_regime;
    p.extend([
        Property::new("max_position_error", num(s.max_position_error)),
        Property::new("max_orientation_error", num(s.max_orientation_error)),
        Property::new("final_position_error", num(s.final_position_error)),
        Property::new("final_orientation_error", num(s.final_orientation_error)),
        Property::new("min_abs_det", num(s.min_abs_det)),
        Property::new("time_tracking", num(r.tracking)),
        Property::new("time_avoiding", num(r.avoiding)),
        Property::new("time_task_relaxed", num(r.task_relaxed)),
        Property::new("time_damped", num(r.damped)),
        Property::new("time_collision", num(r.collision)),
        Property::new("steps", s.steps.to_string()),
    ]);
    if let Some(a) = &s.avoidability {
        p.push(Property::new("avoidable", a.avoidable.to_string()));
    }
    p
}
