//! The visual log of a run in Rerun (feature `rerun`): a [`crate::sim::Observer`] that writes every
//! (or every N-th) step to a [`rerun::RecordingStream`]. Link and obstacle poses and all plots
//! are buffered and sent as columns every 128 logged steps and at [`RerunLogger::finish`];
//! the avoidance geometry and the events are logged as they happen.
//!
//! Layout, on the timelines `step` (sequence) and `sim_time` (duration), right-handed z-up:
//!
//! | entity | what |
//! |---|---|
//! | `world/robot/<link>` | the link's pose, one `Transform3D` per logged step |
//! | `world/robot/<link>/collision/<i>` | static collision shape (and its origin in the link) |
//! | `world/robot/<link>/visual/<i>` | static visual mesh, where the URDF has one |
//! | `world/robot/<tip>` | also the tip's frame axes |
//! | `world/obstacles/<name>` | pose (per step when scripted), static `shape` (a point cloud's points, each its radius), plane `normal` arrow |
//! | `world/avoidance/witness` | witness segment of every pair within the influence distance, green (safe) → red (violated) |
//! | `world/avoidance/attachment`, `world/avoidance/z_c` | attachment points and z_c directions of the active chains (these three every tenth logged step, at events and at the last step) |
//! | `world/task/path`, `world/task/target` | the target path (static) and the target pose axes |
//! | `world/witness/<link>` | where a violation was kept in time ([`RerunLogger::log_witness`]): the motion that kept task and clearance, a grey ghost of the robot, one pose a 0.02 s slice from t = 0 to the violation |
//! | `metrics/clearance/<link>/<obstacle>` | signed distance of every (moving link, obstacle) pair; `<link>/<other link>_self` for self-collision pairs within reach |
//! | `metrics/z_c_rate`, `metrics/active_chains` | ż_c of the nearest active chain (0 when none), chain count |
//! | `metrics/binding_guards`, `metrics/task_residual` | guards that bind (DESIGN §4), the relaxed task's rate residual (0 when exact) |
//! | `metrics/escape/active`, `metrics/escape/staying`, `metrics/escape/gain` | whether the step takes the look-ahead escape (1) and, while it does, the clearance predicted for staying put and the gain of its direction (m) |
//! | `metrics/det`, `metrics/sigma_min` | det(K N_sa) and σ_min of the solved system |
//! | `metrics/error/position`, `metrics/error/orientation` | tracking errors |
//! | `joints/q/<joint>`, `joints/qdot/<joint>` | joint positions and rates |
//! | `events` | `TextLog`: pair activated/released, limit reached, singularity entered/left, stop |

use rerun::RecordingStream;
use thiserror::Error;

use crate::control::Event;
use crate::kinematics::{Geometry, LinkId, Shape};
use crate::sim::Scene;
use crate::sim::{Observer, StepView};
use crate::spatial::screw::Pose;
use crate::world::{self, Pair};

/// Logging failures.
#[derive(Debug, Error)]
pub enum LogError {
    /// The recording stream refused data or could not be opened.
    #[error("rerun: {0}")]
    Stream(String),
}

impl From<rerun::RecordingStreamError> for LogError {
    fn from(e: rerun::RecordingStreamError) -> Self {
        LogError::Stream(e.to_string())
    }
}

/// An entity-path-safe version of a URDF or scene name.
pub fn entity_name(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn transform(p: &Pose) -> rerun::Transform3D {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&p.rotation);
    let t = p.translation.vector;
    rerun::Transform3D::from_translation_rotation(
        [t.x as f32, t.y as f32, t.z as f32],
        rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
    )
}

fn v3(v: &nalgebra::Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

const PALETTE: [[u8; 4]; 6] = [
    [230, 140, 30, 255],
    [70, 130, 200, 255],
    [120, 180, 90, 255],
    [200, 90, 120, 255],
    [150, 120, 200, 255],
    [110, 110, 120, 255],
];

/// Red below the safety distance, then from orange (at the safety distance) to green (at the
/// influence distance and beyond).
fn clearance_color(d: f64, safety: f64, influence: f64) -> rerun::Color {
    if d < safety {
        return rerun::Color::from_rgb(255, 0, 0);
    }
    let s = ((d - safety) / (influence - safety)).clamp(0.0, 1.0);
    rerun::Color::from_rgb((255.0 * (1.0 - s)) as u8, (80.0 + 175.0 * s) as u8, 40)
}

/// One entity's buffered values with their times.
struct Column<T> {
    path: String,
    steps: Vec<i64>,
    times: Vec<f64>,
    values: Vec<T>,
}

impl<T> Column<T> {
    fn new(path: String) -> Self {
        Column {
            path,
            steps: Vec::new(),
            times: Vec::new(),
            values: Vec::new(),
        }
    }

    /// The two time columns of what is buffered, emptying them.
    fn take_index(&mut self) -> [rerun::TimeColumn; 2] {
        [
            rerun::TimeColumn::new_sequence("step", self.steps.drain(..)),
            rerun::TimeColumn::new_duration_secs("sim_time", self.times.drain(..)),
        ]
    }
}

/// Finds or adds the column of `path`, then appends a value.
fn push<T>(columns: &mut Vec<Column<T>>, path: &str, step: usize, t: f64, value: T) {
    let i = match columns.iter().position(|c| c.path == path) {
        Some(i) => i,
        None => {
            columns.push(Column::new(path.to_string()));
            columns.len() - 1
        }
    };
    let c = &mut columns[i];
    c.steps.push(step as i64);
    c.times.push(t);
    c.values.push(value);
}

/// Per-step values buffered per entity and sent as columns: one chunk per entity per flush
/// instead of one log call per value (a step has a pose per link and a dozen plots).
#[derive(Default)]
struct Series {
    scalars: Vec<Column<f64>>,
    poses: Vec<Column<([f32; 3], rerun::Quaternion)>>,
    pending: usize,
}

impl Series {
    /// Steps buffered before the poses and plots are sent (each send is one chunk per
    /// entity, and the recording keeps an index entry per chunk).
    const FLUSH_EVERY: usize = 1024;

    fn push(&mut self, path: &str, step: usize, t: f64, value: f64) {
        push(&mut self.scalars, path, step, t, value);
    }

    fn push_pose(&mut self, path: &str, step: usize, t: f64, p: &Pose) {
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&p.rotation);
        let quat = rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
        push(&mut self.poses, path, step, t, (v3(&p.translation.vector), quat));
    }

    fn flush(&mut self, rec: &RecordingStream) -> Result<(), LogError> {
        let serialization = |e: rerun::SerializationError| LogError::Stream(e.to_string());
        for c in self.poses.iter_mut().filter(|c| !c.steps.is_empty()) {
            let (ts, qs): (Vec<[f32; 3]>, Vec<rerun::Quaternion>) = c.values.drain(..).unzip();
            let columns = rerun::Transform3D::update_fields()
                .with_many_translation(ts)
                .with_many_quaternion(qs)
                .columns_of_unit_batches()
                .map_err(serialization)?;
            rec.send_columns(c.path.clone(), c.take_index(), columns)?;
        }
        for c in self.scalars.iter_mut().filter(|c| !c.steps.is_empty()) {
            let columns = rerun::Scalars::new(c.values.drain(..))
                .columns_of_unit_batches()
                .map_err(serialization)?;
            rec.send_columns(c.path.clone(), c.take_index(), columns)?;
        }
        self.pending = 0;
        Ok(())
    }
}

/// Writes a run to a recording stream.
pub struct RerunLogger {
    rec: RecordingStream,
    every: usize,
    last_step: usize,
    links: Vec<String>,
    joints: Vec<String>,
    obstacles: Vec<String>,
    error: Option<LogError>,
    logged_steps: usize,
    series: Series,
}

impl RerunLogger {
    /// Logs into `rec`, every `every`-th step (at least 1), plus steps with events and the
    /// last one.
    pub fn new(rec: RecordingStream, every: usize) -> Self {
        RerunLogger {
            rec,
            every: every.max(1),
            last_step: usize::MAX,
            links: Vec::new(),
            joints: Vec::new(),
            obstacles: Vec::new(),
            error: None,
            logged_steps: 0,
            series: Series::default(),
        }
    }

    /// How many steps were logged.
    pub fn logged_steps(&self) -> usize {
        self.logged_steps
    }

    /// Flushes the stream and reports the first logging error, if any.
    pub fn finish(mut self) -> Result<usize, LogError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        self.series.flush(&self.rec)?;
        self.rec
            .flush_blocking()
            .map_err(|e| LogError::Stream(e.to_string()))?;
        Ok(self.logged_steps)
    }

    /// Logs the witness of `summary`'s verdict in time, if it has one (a violation kept in
    /// time: a motion from the start that kept task and clearance), as a grey ghost of the
    /// robot under `world/witness/` on both timelines (step = t / dt, rounded); call before
    /// [`RerunLogger::finish`]. Returns how many postures it logged (0: no witness).
    pub fn log_witness(&mut self, scene: &Scene, summary: &crate::sim::Summary) -> Result<usize, LogError> {
        let Some(a) = summary.avoidability.as_ref().filter(|a| !a.witness.is_empty()) else {
            return Ok(0);
        };
        let robot = &scene.robot;
        let links: Vec<String> = robot
            .links
            .iter()
            .map(|l| format!("world/witness/{}", entity_name(&l.name)))
            .collect();
        for (l, path) in robot.links.iter().zip(&links) {
            for (ci, c) in l.collisions.iter().enumerate() {
                self.log_shape(&format!("{path}/collision/{ci}"), c, [170, 170, 180, 90])?;
            }
        }
        for (t, q) in &a.witness {
            let k = robot
                .forward(q)
                .map_err(|e| LogError::Stream(format!("the witness at {t} s: {e}")))?;
            let step = (t / scene.dt).round() as usize;
            for (i, path) in links.iter().enumerate() {
                self.series
                    .push_pose(path, step, *t, &robot.link_pose(&k, LinkId(i)));
            }
        }
        Ok(a.witness.len())
    }

    fn keep(&mut self, r: Result<(), LogError>) {
        if let Err(e) = r
            && self.error.is_none()
        {
            self.error = Some(e);
        }
    }

    fn log_shape(&self, path: &str, shape: &Shape, color: [u8; 4]) -> Result<(), LogError> {
        self.rec.log_static(path.to_string(), &transform(&shape.origin))?;
        self.log_geometry(path, &shape.geometry, color)
    }

    /// Draws one geometry at `path` (static): the same match for link shapes and obstacles.
    fn log_geometry(&self, path: &str, g: &Geometry, color: [u8; 4]) -> Result<(), LogError> {
        let c = rerun::Color::from_unmultiplied_rgba(color[0], color[1], color[2], color[3]);
        match g {
            Geometry::Plane => {
                self.rec.log_static(
                    path.to_string(),
                    &rerun::Boxes3D::from_centers_and_half_sizes([[0.0, 0.0, -0.005]], [[1.0, 1.0, 0.005]])
                        .with_colors([c])
                        .with_fill_mode(rerun::FillMode::Solid),
                )?;
                let parent = path.rsplit_once('/').map_or(path, |(p, _)| p);
                self.rec.log_static(
                    format!("{parent}/normal"),
                    &rerun::Arrows3D::from_vectors([[0.0, 0.0, 0.2]])
                        .with_colors([rerun::Color::from_rgb(80, 160, 255)]),
                )?
            }
            Geometry::Box { size } => self.rec.log_static(
                path.to_string(),
                &rerun::Boxes3D::from_half_sizes([[
                    size.x as f32 / 2.0,
                    size.y as f32 / 2.0,
                    size.z as f32 / 2.0,
                ]])
                .with_colors([c])
                .with_fill_mode(rerun::FillMode::Solid),
            )?,
            Geometry::Cylinder { radius, length } => self.rec.log_static(
                path.to_string(),
                &rerun::Cylinders3D::from_lengths_and_radii([*length as f32], [*radius as f32])
                    .with_colors([c]),
            )?,
            Geometry::Capsule { radius, length } => self.rec.log_static(
                path.to_string(),
                &rerun::Capsules3D::from_lengths_and_radii([*length as f32], [*radius as f32])
                    .with_translations([[0.0, 0.0, -(*length as f32) / 2.0]])
                    .with_colors([c]),
            )?,
            Geometry::Sphere { radius } => self.rec.log_static(
                path.to_string(),
                &rerun::Ellipsoids3D::from_radii([*radius as f32])
                    .with_colors([c])
                    .with_fill_mode(rerun::FillMode::Solid),
            )?,
            Geometry::Mesh {
                path: file, scale, ..
            } => {
                if let Some(file) = file
                    && let Ok((v, t)) = world::load_mesh(file, scale)
                {
                    self.log_mesh(path, &v, &t, color)?;
                }
            }
            // Drawn from the obstacle's own points (`log_static_scene`): the kind has none.
            Geometry::Points { .. } => {}
        }
        Ok(())
    }

    fn log_mesh(&self, path: &str, v: &[[f64; 3]], t: &[[u32; 3]], color: [u8; 4]) -> Result<(), LogError> {
        let pos: Vec<[f32; 3]> = v
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect();
        self.rec.log_static(
            path.to_string(),
            &rerun::Mesh3D::new(pos)
                .with_triangle_indices(t.iter().map(|x| rerun::TriangleIndices::from(*x)))
                .with_albedo_factor(rerun::Rgba32::from_unmultiplied_rgba(
                    color[0], color[1], color[2], color[3],
                )),
        )?;
        Ok(())
    }

    fn log_static_scene(&mut self, scene: &Scene) -> Result<(), LogError> {
        blueprint().send(&self.rec, Default::default())?;
        let robot = &scene.robot;
        self.rec
            .log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        self.links = robot
            .links
            .iter()
            .map(|l| format!("world/robot/{}", entity_name(&l.name)))
            .collect();
        self.joints = robot.joints.iter().map(|j| entity_name(&j.name)).collect();
        self.obstacles = scene
            .obstacles
            .iter()
            .map(|o| entity_name(&o.obstacle.name))
            .collect();
        for (i, l) in robot.links.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            for (ci, c) in l.collisions.iter().enumerate() {
                self.log_shape(&format!("{}/collision/{ci}", self.links[i]), c, color)?;
            }
            for (vi, v) in l.visuals.iter().enumerate() {
                if matches!(v.geometry, Geometry::Mesh { .. }) {
                    self.log_shape(&format!("{}/visual/{vi}", self.links[i]), v, color)?;
                }
            }
        }
        self.rec
            .log_static(self.links[robot.tip.0].clone(), &rerun::TransformAxes3D::new(0.1))?;
        for (oi, o) in scene.obstacles.iter().enumerate() {
            let base = format!("world/obstacles/{}", self.obstacles[oi]);
            if o.keys.is_empty() {
                self.rec.log_static(base.clone(), &transform(&o.obstacle.pose))?;
            }
            self.log_geometry(&format!("{base}/shape"), &o.obstacle.kind, [150, 150, 160, 140])?;
            if let Some(cloud) = o.obstacle.cloud() {
                self.rec.log_static(
                    format!("{base}/shape"),
                    &rerun::Points3D::new(
                        cloud
                            .points()
                            .iter()
                            .map(|p| [p.x as f32, p.y as f32, p.z as f32]),
                    )
                    .with_radii([cloud.radius() as f32])
                    .with_colors([rerun::Color::from_unmultiplied_rgba(150, 150, 160, 200)]),
                )?;
            }
        }
        // The target path, sampled.
        let duration = scene.trajectory.duration().max(scene.dt);
        let n = 200;
        let path: Vec<[f32; 3]> = (0..=n)
            .map(|i| {
                v3(&scene
                    .trajectory
                    .sample(duration * i as f64 / n as f64)
                    .pose
                    .translation
                    .vector)
            })
            .collect();
        self.rec.log_static(
            "world/task/path",
            &rerun::LineStrips3D::new([path]).with_colors([rerun::Color::from_rgb(255, 220, 60)]),
        )?;
        self.rec
            .log_static("world/task/target", &rerun::TransformAxes3D::new(0.08))?;
        Ok(())
    }

    fn log_step(&mut self, scene: &Scene, r: &StepView<'_>) -> Result<(), LogError> {
        let rec = &self.rec;
        let robot = &scene.robot;
        let (k, obstacles, report) = (r.kinematics, r.obstacles, r.report);
        // Avoidance geometry and events go out per step; poses and plots are buffered in
        // `series` and sent as columns.
        rec.set_time_sequence("step", r.step as i64);
        rec.set_duration_secs("sim_time", r.t);
        for (i, path) in self.links.iter().enumerate() {
            self.series
                .push_pose(path, r.step, r.t, &robot.link_pose(k, LinkId(i)));
        }
        for (oi, o) in scene.obstacles.iter().enumerate() {
            if !o.keys.is_empty() {
                let path = format!("world/obstacles/{}", self.obstacles[oi]);
                self.series.push_pose(&path, r.step, r.t, &obstacles[oi].pose);
            }
        }
        self.series
            .push_pose("world/task/target", r.step, r.t, &r.target.pose);

        // Witness segments of every pair within the influence distance.
        let a = &scene.params.avoidance;
        // The avoidance geometry goes out every tenth logged step (and at events and the last
        // step): a viewer shows no more, and every logged row costs the recording memory.
        let geometry_due = self.logged_steps % 10 == 1 || !r.events.is_empty() || r.step >= self.last_step;
        if geometry_due {
            let near: Vec<&Pair> = report
                .pairs
                .iter()
                .filter(|p| p.distance < a.influence_distance)
                .collect();
            rec.log(
                "world/avoidance/witness",
                &rerun::LineStrips3D::new(
                    near.iter()
                        .map(|p| [v3(&p.point_on_obstacle), v3(&p.point_on_link)]),
                )
                .with_colors(
                    near.iter()
                        .map(|p| clearance_color(p.distance, a.safety_distance, a.influence_distance)),
                )
                .with_radii([rerun::Radius::new_ui_points(2.0)]),
            )?;
            rec.log(
                "world/avoidance/attachment",
                &rerun::Points3D::new(report.chains.iter().map(|c| v3(&c.contact.attachment)))
                    .with_radii([0.015])
                    .with_colors([rerun::Color::from_rgb(255, 60, 200)]),
            )?;
            rec.log(
                "world/avoidance/z_c",
                &rerun::Arrows3D::from_vectors(report.chains.iter().map(|c| v3(&(c.contact.normal * 0.15))))
                    .with_origins(report.chains.iter().map(|c| v3(&c.contact.attachment)))
                    .with_colors([rerun::Color::from_rgb(255, 60, 200)]),
            )?;
        }

        // Clearance of every (moving link, obstacle) pair the controller measured (those within
        // the report distance).
        let (step, t) = (r.step, r.t);
        for p in report.pairs.iter().filter(|p| robot.link(p.link).body > 0) {
            let path = format!(
                "metrics/clearance/{}/{}",
                entity_name(&robot.link(p.link).name),
                self.obstacles[p.obstacle]
            );
            self.series.push(&path, step, t, p.distance);
        }
        // Self-collision pairs within reach: the two links, the second marked "(self)".
        for p in &report.self_pairs {
            let path = format!(
                "metrics/clearance/{}/{}_self",
                entity_name(&robot.link(p.a).name),
                entity_name(&robot.link(p.b).name)
            );
            self.series.push(&path, step, t, p.distance);
        }
        let z = report.chains.first().map(|c| c.z_rate).unwrap_or(0.0);
        let metrics = [
            ("metrics/z_c_rate", z),
            ("metrics/active_chains", report.chains.len() as f64),
            (
                "metrics/binding_guards",
                report.guards.iter().filter(|g| g.binding).count() as f64,
            ),
            (
                "metrics/task_residual",
                match r.regime {
                    crate::control::Regime::TaskRelaxed { residual } => residual,
                    _ => 0.0,
                },
            ),
            ("metrics/det", r.monitor.det),
            ("metrics/sigma_min", r.monitor.sigma_min),
            ("metrics/error/position", report.position_error),
            ("metrics/error/orientation", report.orientation_error),
        ];
        for (path, v) in metrics {
            self.series.push(path, step, t, v);
        }
        // The look-ahead escape (DESIGN §4): on or off, and while on, the clearance predicted
        // for staying put and the gain of the direction taken.
        self.series.push(
            "metrics/escape/active",
            step,
            t,
            f64::from(u8::from(report.escape.is_some())),
        );
        if let Some(e) = report.escape {
            self.series.push("metrics/escape/staying", step, t, e.stay);
            self.series.push("metrics/escape/gain", step, t, e.gain);
        }
        for (i, j) in self.joints.iter().enumerate() {
            self.series.push(&format!("joints/q/{j}"), step, t, r.q[i]);
            self.series.push(&format!("joints/qdot/{j}"), step, t, r.qdot[i]);
        }
        self.series.pending += 1;
        if self.series.pending >= Series::FLUSH_EVERY {
            self.series.flush(&self.rec)?;
            // Wait until the sink has written what it holds, so a long run's memory stays
            // bounded instead of growing with the recording.
            self.rec
                .flush_blocking()
                .map_err(|e| LogError::Stream(e.to_string()))?;
        }
        Ok(())
    }

    fn log_events(&self, scene: &Scene, r: &StepView<'_>) -> Result<(), LogError> {
        for e in r.events {
            let (level, text) = (level(e), e.describe(&scene.robot, r.obstacles));
            self.rec
                .log("events", &rerun::TextLog::new(text).with_level(level))?;
        }
        Ok(())
    }
}

/// The default layout: the 3D scene with the event log under it on the left; on the right
/// the clearances, the z_c rate, the singularity monitor, the tracking errors and the joints.
pub fn blueprint() -> rerun::blueprint::Blueprint {
    use rerun::blueprint::components::PanelState;
    use rerun::blueprint::{
        Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial3DView, Tabs, TextLogView,
        TimeSeriesView, Vertical,
    };
    let left = Vertical::new([
        Spatial3DView::new("scene").with_origin("world").into(),
        TextLogView::new("events").with_origin("events").into(),
    ])
    .with_row_shares([4.0, 1.0]);
    let right = Vertical::new([
        TimeSeriesView::new("clearance (m)")
            .with_origin("metrics/clearance")
            .into(),
        TimeSeriesView::new("z_c rate (m/s) and active chains")
            .with_contents([
                "metrics/z_c_rate",
                "metrics/active_chains",
                "metrics/binding_guards",
                "metrics/task_residual",
            ])
            .into(),
        TimeSeriesView::new("look-ahead escape: active, staying and gain (m)")
            .with_origin("metrics/escape")
            .into(),
        TimeSeriesView::new("singularity monitor: det(K N_sa), σ_min")
            .with_contents(["metrics/det", "metrics/sigma_min"])
            .into(),
        TimeSeriesView::new("tracking error")
            .with_origin("metrics/error")
            .into(),
        Tabs::new([
            TimeSeriesView::new("q").with_origin("joints/q").into(),
            TimeSeriesView::new("q̇").with_origin("joints/qdot").into(),
        ])
        .into(),
    ]);
    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([3.0, 2.0]))
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
}

/// The level of an event's log line.
pub fn level(e: &Event) -> rerun::TextLogLevel {
    use rerun::TextLogLevel as L;
    match e {
        Event::PairActivated { .. } | Event::PairReleased { .. } | Event::SingularityLeft => L::INFO.into(),
        Event::TaskRestored => L::INFO.into(),
        Event::LimitReached { .. }
        | Event::SingularityEntered { .. }
        | Event::SafetyEntered { .. }
        | Event::TaskRelaxed { .. } => L::WARN.into(),
        Event::VelocityLimited { .. } => L::DEBUG.into(),
        Event::Stopped | Event::Collision { .. } | Event::SelfCollision { .. } => L::ERROR.into(),
    }
}

impl Observer for RerunLogger {
    fn start(&mut self, scene: &Scene) {
        self.last_step = crate::sim::step_count(scene);
        let r = self.log_static_scene(scene);
        self.keep(r);
    }

    fn step(&mut self, scene: &Scene, record: &StepView<'_>) {
        let due = record.step.is_multiple_of(self.every)
            || !record.events.is_empty()
            || record.step >= self.last_step;
        if !due {
            return;
        }
        self.logged_steps += 1;
        let r = self.log_step(scene, record);
        self.keep(r);
        let r = self.log_events(scene, record);
        self.keep(r);
    }
}
