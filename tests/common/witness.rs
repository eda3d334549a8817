//! The witness of a verdict in time of "kept", checked against what it claims.

use assur::control::avoidance::ESCAPE_HEADROOM;
use assur::control::selfmotion::SelfMotion;
use assur::davies::virtual_chain::TaskMask;
use assur::kinematics::Robot;
use assur::reach::{InTime, InTimeOptions, Timeline, in_time};
use assur::sim::{Avoidability, Scene};
use assur::world::{Ahead, Obstacle, RobotGeometry};

/// How much wider than the velocity limits the verdict takes a slice's range.
const BEND: f64 = 1.05;

/// Checks that `verdict`'s witness (from `(t0, t1)`, at safety distance `d_s`) is a motion
/// that kept task and clearance: it starts at `t0` and ends at `t1`, a posture a slice, each
/// on the target within 1e-6 and at least `d_s − slack` from every obstacle at its time,
/// ending at the verdict's clearance; between any two postures each joint moved at most its
/// velocity limit (times the options' `speed_share`) times the time between them, 5% wide,
/// plus two spacings. `Err` names the first claim that fails.
pub fn check(
    (robot, shapes, mask): (&Robot, &RobotGeometry, TaskMask),
    (world, obstacles): (&dyn Timeline, &[Obstacle]),
    (t0, t1, d_s): (f64, f64, f64),
    options: &InTimeOptions,
    verdict: &InTime,
) -> Result<(), String> {
    let w = &verdict.witness;
    if verdict.lost_at.is_some() {
        return if w.is_empty() {
            Ok(())
        } else {
            Err("a lost verdict has a witness".into())
        };
    }
    let (Some(first), Some(last)) = (w.first(), w.last()) else {
        return Err("a kept verdict has no witness".into());
    };
    if (first.0 - t0).abs() > 1e-12 || (last.0 - t1).abs() > 1e-12 {
        return Err(format!(
            "the witness spans {} to {}, not {t0} to {t1}",
            first.0, last.0
        ));
    }
    let mut sm = SelfMotion::new(robot, shapes, mask, obstacles.len());
    let mut now = obstacles.to_vec();
    let mut end = f64::NAN;
    for (k, (t, q)) in w.iter().enumerate() {
        if k > 0 && !(t - w[k - 1].0 > 0.0 && t - w[k - 1].0 <= options.slice + 1e-12) {
            return Err(format!("posture {k} at {t} s is not a slice after the last"));
        }
        let e = sm.task_error(robot, q, &world.target_at(*t));
        if !e.within(1e-6) {
            return Err(format!("posture {k} at {t} s is off the target: {e:?}"));
        }
        world.obstacles_at(*t, &mut now);
        let ahead = Ahead {
            obstacles: &now,
            seconds: 0.0,
        };
        let c = sm
            .clearance(robot, shapes, q, ahead, f64::INFINITY)
            .map_err(|e| e.to_string())?;
        if c < d_s - options.slack - 1e-9 {
            return Err(format!(
                "posture {k} at {t} s is {c} m from an obstacle, under d_s − slack"
            ));
        }
        end = c;
    }
    if verdict.clearance.is_none_or(|v| (v - end).abs() > 1e-9) {
        return Err(format!(
            "the witness ends {end} m clear, the verdict says {:?}",
            verdict.clearance
        ));
    }
    for (a, (ta, qa)) in w.iter().enumerate() {
        for (tb, qb) in &w[a + 1..] {
            for ((j, x), y) in robot.joints.iter().zip(qa).zip(qb) {
                let room = j.limits.velocity * options.speed_share * (tb - ta) * BEND + 2.0 * options.spacing;
                if (y - x).abs() > room {
                    return Err(format!(
                        "joint {} moved {} from {ta} s to {tb} s, more than {room}",
                        j.name,
                        (y - x).abs()
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The verdict in time of `s` up to `a.t`, judged again with all of the velocity limits and
/// with the escape's share of them: each witness holds what it claims (a verdict of "kept"
/// comes with a motion that kept task and clearance), and the summary's witness and its
/// time lost within the share are these.
pub fn rejudge(s: &Scene, a: &Avoidability) -> Result<(), String> {
    let obstacles: Vec<Obstacle> = s.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let p = &s.params.avoidance;
    let mut options = InTimeOptions {
        self_pairs: assur::reach::self_pairs(&s.robot, &s.geometry, p, &s.q0).map_err(|e| e.to_string())?,
        self_safety: p.self_safety_distance,
        ..Default::default()
    };
    let geometry = (&s.robot, &s.geometry);
    let spec = (&s.robot, &s.geometry, s.params.mask);
    let world = (s as &dyn Timeline, &obstacles[..]);
    let mut verdicts = Vec::new();
    for share in [1.0, ESCAPE_HEADROOM] {
        options.speed_share = share;
        let v = in_time(
            geometry,
            s.params.mask,
            world,
            (0.0, a.t),
            &s.q0,
            p.safety_distance,
            &options,
        )
        .map_err(|e| e.to_string())?
        .ok_or("no verdict")?;
        check(spec, world, (0.0, a.t, p.safety_distance), &options, &v)?;
        verdicts.push(v);
    }
    if verdicts[0].lost_at.is_some() || verdicts[0].witness != a.witness {
        return Err(format!(
            "judged again: lost at {:?}, or another witness",
            verdicts[0].lost_at
        ));
    }
    if verdicts[1].lost_at != a.lost_in_time_within_headroom_at {
        return Err(format!(
            "within the headroom lost at {:?}, the summary says {:?}",
            verdicts[1].lost_at, a.lost_in_time_within_headroom_at
        ));
    }
    Ok(())
}
