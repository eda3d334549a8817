//! Collision avoidance through `z_c` (DESIGN §4): which (link, obstacle) pairs get a
//! collision chain, where it attaches, and the law that commands its `ż_c`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::kinematics::{LinkId, Robot};

/// The law that commands `ż_c` of an active pair.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// `ż_c = max(ḋ_free, −ξ (d − d_s)/(d_i − d_s))`: the free motion unless it approaches
    /// faster than allowed; pushes away below the safety distance.
    #[default]
    Damper,
    /// `ż_c = 0`: the seed's pure kinematic constraint (the distance is frozen).
    Hold,
    /// `ż_c = k (d_ref − d)`.
    Track,
}

/// Which pairs get the collision chains.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// Nearest first, whatever the row (the seed's rule): a pair on a link the task fixes
    /// makes K N_sa singular and the solver damps.
    Nearest,
    /// Nearest first among the pairs whose row self-motion can act on (authority at least
    /// [`MIN_AUTHORITY`], DESIGN §4); a pair without authority
    /// gets no chain, so K N_sa stays regular, and its guard (the prioritised solve) keeps
    /// it at the safety distance by relaxing the task.
    #[default]
    Authority,
}

/// Where a collision chain attaches on its link. In scenes: `attach = "witness"` or
/// `attach = { link = "link3", point = [x, y, z] }`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", untagged)]
pub enum Attachment {
    /// At the witness point of the nearest pair (default).
    #[default]
    Witness,
    /// At a fixed point of one link (the seed's elbow); only that link's pairs get chains.
    Fixed {
        /// The link, by name (resolved once, by [`Attachment::resolve`]).
        link: String,
        /// The point in the link's frame.
        point: [f64; 3],
    },
}

impl<'de> Deserialize<'de> for Attachment {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Fixed {
            link: String,
            point: [f64; 3],
        }
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Attachment;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("\"witness\" or { link = \"<link>\", point = [x, y, z] }")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Attachment, E> {
                match v {
                    "witness" => Ok(Attachment::Witness),
                    other => Err(E::custom(format!(
                        "`{other}` is not \"witness\" or {{ link, point }}"
                    ))),
                }
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<Attachment, A::Error> {
                let f = Fixed::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(Attachment::Fixed {
                    link: f.link,
                    point: f.point,
                })
            }
        }
        d.deserialize_any(V)
    }
}

impl Attachment {
    /// The link and point of a fixed attachment, resolved against `robot`: `Ok(None)` for
    /// the witness point; an error naming the link when it is unknown or no joint moves it.
    pub fn resolve(&self, robot: &Robot) -> Result<Option<(LinkId, Vector3<f64>)>, String> {
        match self {
            Attachment::Witness => Ok(None),
            Attachment::Fixed { link, point } => {
                let id = robot.link_id(link).map_err(|e| e.to_string())?;
                if robot.link(id).body == 0 {
                    return Err(format!("no joint moves link `{link}`"));
                }
                Ok(Some((id, Vector3::from(*point))))
            }
        }
    }
}

/// Parameters of the avoidance (the `[avoidance]` section of a scene).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Avoidance {
    /// The `ż_c` law.
    pub law: Law,
    /// Safety distance `d_s` (m).
    pub safety_distance: f64,
    /// Influence distance `d_i` (m), `> d_s`: pairs farther away are inactive.
    pub influence_distance: f64,
    /// Approach speed `ξ` allowed at `d_i` (m/s).
    pub approach_speed: f64,
    /// Gain `k` of the `track` law (1/s).
    pub track_gain: f64,
    /// Reference distance `d_ref` of the `track` law (m).
    pub track_distance: f64,
    /// Attachment of the chains.
    pub attach: Attachment,
    /// Largest number of chains (default: the redundancy).
    pub max_chains: Option<usize>,
    /// Largest number of chains on pairs with the same obstacle (default 2, within
    /// `max_chains`: a ball at an elbow can sink two links at once, and one chain on the
    /// nearest left the other to a guard that got 0.001–0.02 of the rate it asked for;
    /// adjacent links near one obstacle give nearly equal rows, which the authority
    /// selection refuses, its authority counting the rows already chosen; under
    /// `selection = "nearest"` they would make K N_sa badly conditioned: 1 there. The
    /// default was 1 before 2026-12-22).
    pub chains_per_obstacle: usize,
    /// Pairs farther apart than this are not measured (m), at least `influence_distance`.
    pub report_distance: f64,
    /// Which pairs get the chains.
    pub selection: Selection,
    /// Horizon τ of the last-resort guards (s): a pair without a chain may approach its
    /// safety distance at most at `(d − d_s)/τ` (a few control periods).
    pub guard_horizon: f64,
    /// Check pairs of the robot's own links (DESIGN §4, issue 9 item 5): links at least two
    /// joints apart, except pairs closer than `self_safety_distance` at the first posture.
    pub self_collision: bool,
    /// Safety distance between two links of the robot (m), usually smaller than the one to
    /// obstacles.
    pub self_safety_distance: f64,
    /// Pairs of links never checked for self-collision (an SRDF's `<disable_collisions>`,
    /// or written out). When given, exactly these are skipped (besides links on one rigid
    /// body); when `None`, links less than two joints apart and pairs closer than
    /// `self_safety_distance` at the start.
    pub disabled_pairs: Option<Vec<[String; 2]>>,
    /// The look-ahead escape over the self-motion (DESIGN §4, "Escape"; `[avoidance.escape]`).
    pub escape: Escape,
}

/// The escape over the self-motion (DESIGN §4): when the clearance predicted for staying put
/// falls below the safety distance within the look-ahead (`horizon`), both
/// signs of every null-space direction are tried `step` ahead in projected substeps, each
/// scored by its smallest clearance with the obstacles moved along their twists to the time
/// the escape would reach it, and the self-motion is steered toward the best, above the rest
/// posture and below the task and the guards, in the velocity headroom the task leaves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Escape {
    /// Whether the escape runs (the annihilator method only).
    pub enabled: bool,
    /// How far ahead the obstacles are seen (s): staying put is judged at `substeps` times
    /// up to this, and a path's end is held to it.
    pub horizon: f64,
    /// How far each direction is tried (rad along the unit joint-space direction).
    pub step: f64,
    /// In how many projected steps.
    pub substeps: usize,
    /// The escape's speed along its direction (rad/s), scaled down to the headroom the
    /// task leaves under the velocity limits; the search walks its paths at this speed.
    pub speed: f64,
    /// How often the search runs (s); its direction is kept in between.
    pub refresh: f64,
    /// The gain over staying put below which no escape is taken, as a share of the band
    /// `influence_distance − safety_distance` (scale-free).
    pub margin: f64,
}

impl Default for Escape {
    fn default() -> Self {
        Escape {
            enabled: true,
            horizon: 2.0,
            step: 1.6,
            substeps: 8,
            speed: 2.0,
            refresh: 0.02,
            margin: 0.1,
        }
    }
}

impl Default for Avoidance {
    fn default() -> Self {
        Avoidance {
            law: Law::Damper,
            safety_distance: 0.05,
            influence_distance: 0.15,
            approach_speed: 0.1,
            track_gain: 5.0,
            track_distance: 0.1,
            attach: Attachment::Witness,
            max_chains: None,
            chains_per_obstacle: 2,
            report_distance: 1.0,
            selection: Selection::Authority,
            guard_horizon: 0.02,
            self_collision: true,
            self_safety_distance: 0.01,
            disabled_pairs: None,
            escape: Escape::default(),
        }
    }
}

impl Avoidance {
    /// Checks the numbers: `Err((key, reason))` for the first one that cannot be used, the key
    /// as in a scene (`avoidance.safety_distance`).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let non_negative = |key: &'static str, v: f64| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err((key, format!("must be a finite number ≥ 0, got {v}")))
            }
        };
        let positive = |key: &'static str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err((key, format!("must be positive, got {v}")))
            }
        };
        non_negative("avoidance.safety_distance", self.safety_distance)?;
        if self.influence_distance.is_nan()
            || self.influence_distance <= self.safety_distance
            || !self.influence_distance.is_finite()
        {
            return Err((
                "avoidance.influence_distance",
                format!(
                    "must be greater than safety_distance ({} ≤ {})",
                    self.influence_distance, self.safety_distance
                ),
            ));
        }
        positive("avoidance.approach_speed", self.approach_speed)?;
        non_negative("avoidance.track_gain", self.track_gain)?;
        non_negative("avoidance.track_distance", self.track_distance)?;
        positive("avoidance.report_distance", self.report_distance)?;
        positive("avoidance.guard_horizon", self.guard_horizon)?;
        non_negative("avoidance.self_safety_distance", self.self_safety_distance)?;
        if self.report_distance < self.influence_distance {
            return Err((
                "avoidance.report_distance",
                "must be at least influence_distance".into(),
            ));
        }
        let e = &self.escape;
        positive("avoidance.escape.horizon", e.horizon)?;
        positive("avoidance.escape.step", e.step)?;
        positive("avoidance.escape.speed", e.speed)?;
        positive("avoidance.escape.refresh", e.refresh)?;
        non_negative("avoidance.escape.margin", e.margin)?;
        if !(1..=16).contains(&e.substeps) {
            return Err((
                "avoidance.escape.substeps",
                format!("must be 1 to 16, got {}", e.substeps),
            ));
        }
        if self.chains_per_obstacle == 0 {
            return Err(("avoidance.chains_per_obstacle", "must be at least 1".into()));
        }
        if let Attachment::Fixed { point, .. } = &self.attach
            && point.iter().any(|v| !v.is_finite())
        {
            return Err(("avoidance.attach.point", "must be finite".into()));
        }
        Ok(())
    }

    /// How urgently a pair at `d` whose free motion changes its distance at `d_dot_free()`
    /// needs a chain (lower first; infinite: no chain). Nearest first (`nearest`: the seed's
    /// rule, and the baselines): `d` within the influence distance. Otherwise (DESIGN §4) the
    /// damper's pairs within reach only while the cap binds (`ḋ_free < cap(d)`: the chain
    /// changes the motion), ranked by the gap to `d_s` their free motion would leave after
    /// the damper's time constant `(d_i − d_s)/ξ`; the `hold` and `track` laws' pairs within
    /// the influence distance. `d_dot_free` is called only by the damper's rule.
    pub fn urgency(&self, d: f64, nearest: bool, d_dot_free: impl FnOnce() -> f64) -> f64 {
        let within = |limit: f64, key: f64| if d < limit { key } else { f64::INFINITY };
        if nearest || self.law != Law::Damper {
            return within(self.influence_distance, d);
        }
        let rate = d_dot_free();
        if rate >= self.cap(d) {
            return f64::INFINITY;
        }
        let horizon = (self.influence_distance - self.safety_distance) / self.approach_speed;
        within(self.reach(), d - self.safety_distance + rate * horizon)
    }

    /// Pairs nearer than this are within reach (m): guarded, and candidates for a chain
    /// (DESIGN §4: about twice the influence distance).
    pub fn reach(&self) -> f64 {
        2.0 * self.influence_distance
    }

    /// The damper's cap line `−ξ (d − d_s)/(d_i − d_s)`: the approach rate allowed at `d`
    /// (negative), a push away below `d_s` (positive).
    pub fn cap(&self, d: f64) -> f64 {
        -self.approach_speed * (d - self.safety_distance) / (self.influence_distance - self.safety_distance)
    }

    /// The last-resort bound on the distance rate of a guarded pair at `d` (DESIGN §4), about
    /// `d_g = d_s + 10⁻⁴ (d_i − d_s)` (10 µm by default): above `d_g`,
    /// `min(−(d − d_g)/τ, cap(d) − cap(d_g))` — the approach that reaches `d_g` no sooner
    /// than τ, and no faster than the cap's line through `d_g`; below,
    /// `min((d_g − d)/τ, ξ)` — back out toward `d_g` within τ, at most at the approach speed
    /// ξ (a start inside is pushed out at the allowed speed, never deeper). The margin and the
    /// restoring rate keep a held pair at `d_s`: the integrator's stages extrapolate the
    /// distance along a frozen normal, which near a curved or sliding contact drifts by a
    /// fraction of a micrometre per step.
    pub fn guard_bound(&self, d: f64) -> f64 {
        self.guard_bound_above(d, self.safety_distance)
    }

    /// [`Avoidance::guard_bound`] about the safety distance `d_s` given (the self-collision
    /// guards use `self_safety_distance`; the cap's slope stays ξ/(d_i − d_s) of the scene).
    pub fn guard_bound_above(&self, d: f64, d_s: f64) -> f64 {
        let band = self.influence_distance - self.safety_distance;
        let target = d_s + 1e-4 * band;
        if d >= target {
            // The cap's line through d_g (it is 10⁻⁴ ξ lower than `cap`), so the bound is
            // continuous there.
            let cap = self.cap(d) - self.cap(target);
            (-(d - target) / self.guard_horizon).min(cap)
        } else {
            ((target - d) / self.guard_horizon).min(self.approach_speed)
        }
    }

    /// The commanded distance rate `ż_c` for a pair at distance `d` whose free motion
    /// (the solution without this pair) changes the distance at `d_dot_free`. Below the safety
    /// distance the damper pushes out at least as fast as a guard does: back to `d_s` within
    /// the guard horizon τ, at most at the approach speed ξ (the cap alone, whose slope is
    /// ξ/(d_i − d_s), took `(d_i − d_s)/ξ` = 0.8 s per e-fold by default).
    pub fn z_rate(&self, d: f64, d_dot_free: f64) -> f64 {
        match self.law {
            Law::Damper => {
                let out = if d < self.safety_distance {
                    ((self.safety_distance - d) / self.guard_horizon).min(self.approach_speed)
                } else {
                    f64::NEG_INFINITY
                };
                d_dot_free.max(self.cap(d)).max(out)
            }
            Law::Hold => 0.0,
            Law::Track => self.track_gain * (self.track_distance - d),
        }
    }
}

/// The authority below which a pair gets no collision chain (DESIGN §4: none below about
/// 0.05): relative, so scale-free.
pub const MIN_AUTHORITY: f64 = 0.05;

/// The authority above which a chain acts with its full law (DESIGN §4).
pub const FULL_AUTHORITY: f64 = 0.1;

/// The share of a joint's velocity limit the escape (DESIGN §4, "Escape") may fill, with the
/// free motion: the verdict in time judges a kept violation again within it
/// ([`crate::sim::Avoidability::lost_in_time_within_headroom_at`]).
pub const ESCAPE_HEADROOM: f64 = 0.9;

/// A chain's strength in `[0, 1]` from its authority: 0 at
/// [`MIN_AUTHORITY`] (where the chain is dropped), 1 from
/// [`FULL_AUTHORITY`] on, a smooth step between — so a chain fades in and out instead of
/// switching from one step to the next. No measured authority (the task rows are singular)
/// is full strength.
pub fn strength(authority: Option<f64>) -> f64 {
    let lo = MIN_AUTHORITY;
    match authority {
        None => 1.0,
        Some(a) => {
            let t = ((a - lo) / (FULL_AUTHORITY - lo)).clamp(0.0, 1.0);
            t * t * (3.0 - 2.0 * t)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn damper_passes_free_motion_and_caps_approach() {
        let a = Avoidance::default();
        // Moving away: untouched.
        assert_eq!(a.z_rate(0.1, 0.3), 0.3);
        // Approaching fast at the influence distance: capped at −ξ.
        assert!((a.z_rate(0.15, -1.0) + 0.1).abs() < 1e-15);
        // At the safety distance the approach speed allowed is zero.
        assert_eq!(a.z_rate(0.05, -1.0), 0.0);
        // Below it the law pushes away, back within the guard horizon, at most at ξ.
        assert!(a.z_rate(0.03, -1.0) > 0.0);
        assert_eq!(a.z_rate(0.03, -1.0), a.approach_speed);
        let just = a.z_rate(0.05 - 1e-4, -1.0);
        assert!((just - 1e-4 / a.guard_horizon).abs() < 1e-12, "{just}");
        // Continuous at d_s.
        assert!(a.z_rate(0.05 - 1e-12, -1.0).abs() < 1e-9);
    }

    #[test]
    fn guard_is_continuous_and_restores_below_its_margin() {
        let a = Avoidance::default();
        let d_g = a.safety_distance + 1e-4 * (a.influence_distance - a.safety_distance);
        // Continuous at d_g, approach allowed above, push away below.
        assert!(a.guard_bound(d_g).abs() < 1e-15);
        assert!(a.guard_bound(d_g + 1e-9) < 0.0 && a.guard_bound(d_g - 1e-9) > 0.0);
        // 1 µm under the margin: back within the horizon, not the cap's near-zero push.
        let below = a.guard_bound(d_g - 1e-6);
        assert!((below - 1e-6 / a.guard_horizon).abs() < 1e-12, "{below}");
        // Deep inside: pushed out at the approach speed, no faster.
        assert_eq!(a.guard_bound(-0.5), a.approach_speed);
    }

    #[test]
    fn chain_strength_ramps_smoothly_with_authority() {
        assert_eq!(strength(Some(MIN_AUTHORITY)), 0.0);
        assert_eq!(strength(Some(FULL_AUTHORITY)), 1.0);
        assert_eq!(strength(Some(0.9)), 1.0);
        assert_eq!(strength(None), 1.0);
        let mid = strength(Some(0.5 * (MIN_AUTHORITY + FULL_AUTHORITY)));
        assert!((mid - 0.5).abs() < 1e-12);
        let mut last = 0.0;
        for i in 0..=100 {
            let w = strength(Some(
                MIN_AUTHORITY + (FULL_AUTHORITY - MIN_AUTHORITY) * i as f64 / 100.0,
            ));
            assert!(w >= last);
            last = w;
        }
    }
}
