//! Fleet views into Rerun entities (the table in the crate docs).

use crate::colors;
use crate::links::Links;
use mesh_node::RobotId;
use mesh_node::control::{Mode, Objective};
use mesh_node::fleet::FleetView;
use mesh_node::metrics::{CONVERGED_FORMATION_ERROR_M, CONVERGED_HEADING_SPREAD_RAD};
use rerun::RecordingStream;
use std::collections::VecDeque;
use std::time::Duration;

/// Why logging failed.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// The recording stream refused.
    #[error("rerun: {0}")]
    Rerun(#[from] rerun::RecordingStreamError),
    /// The recording file could not be made.
    #[error("recording file: {0}")]
    File(String),
    /// The viewer could not be reached or spawned.
    #[error("viewer: {0}")]
    Viewer(String),
}

/// How a fleet is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawOptions {
    /// Body radius drawn for each robot, m.
    pub body_radius_m: f64,
    /// Positions kept per trail.
    pub trail_len: usize,
    /// A trail takes a position, and the trails are logged, every this many ticks (the
    /// trails are most of a recording's bytes: every logged trail is whole).
    pub trail_every_ticks: u64,
}

impl Default for DrawOptions {
    fn default() -> Self {
        Self {
            body_radius_m: 0.17,
            trail_len: 60,
            trail_every_ticks: 10,
        }
    }
}

/// Logs fleet views tick by tick, and events.
pub struct MeshLogger {
    rec: RecordingStream,
    options: DrawOptions,
    ids: Vec<RobotId>,
    trails: Vec<VecDeque<[f32; 2]>>,
    links: Links,
    links_before: Links,
    rev: u64,
    stopped: Vec<bool>,
    styled: bool,
    formed: bool,
}

fn xy(p: nalgebra::Vector2<f64>) -> [f32; 2] {
    [p.x as f32, p.y as f32]
}

impl MeshLogger {
    /// A logger writing to `rec`.
    pub fn new(rec: RecordingStream, options: DrawOptions) -> Self {
        Self {
            rec,
            options,
            ids: Vec::new(),
            trails: Vec::new(),
            links: Links::default(),
            links_before: Links::default(),
            rev: 0,
            stopped: Vec::new(),
            styled: false,
            formed: false,
        }
    }

    /// The recording stream.
    pub fn recording(&self) -> &RecordingStream {
        &self.rec
    }

    /// Logs the static obstacles (circles: centre and radius, m) once.
    pub fn log_obstacles(&self, circles: &[(nalgebra::Vector2<f64>, f64)]) -> Result<(), VizError> {
        if circles.is_empty() {
            return Ok(());
        }
        let points = rerun::Points2D::new(circles.iter().map(|(c, _)| xy(*c)))
            .with_radii(circles.iter().map(|(_, r)| *r as f32))
            .with_colors([rerun::Color::from_rgb(
                colors::OBSTACLE[0],
                colors::OBSTACLE[1],
                colors::OBSTACLE[2],
            )]);
        self.rec.log_static("world/obstacles", &points)?;
        Ok(())
    }

    /// Logs one line in the event log at `level` (`rerun::TextLogLevel::INFO`, `WARN`, ...),
    /// at time `t_s` and tick `step`.
    pub fn log_event(&self, step: u64, t_s: f64, level: &str, text: &str) -> Result<(), VizError> {
        self.rec.set_time_sequence("step", step as i64);
        self.rec.set_duration_secs("sim_time", t_s.max(0.0));
        self.rec.log("events", &rerun::TextLog::new(text).with_level(level))?;
        Ok(())
    }

    fn reset_for(&mut self, ids: &[RobotId]) -> Result<(), VizError> {
        self.ids = ids.to_vec();
        self.trails = vec![VecDeque::with_capacity(self.options.trail_len.min(4096)); ids.len()];
        self.stopped = vec![false; ids.len()];
        self.links = Links::default();
        self.links_before = Links::default();
        self.styled = false;
        let names: Vec<String> = ids.iter().map(|id| id.to_string()).collect();
        let colors: Vec<rerun::Color> = (0..ids.len())
            .map(colors::robot)
            .map(|c| rerun::Color::from_rgb(c[0], c[1], c[2]))
            .collect();
        for path in ["plots/v_mps", "plots/w_radps"] {
            self.rec.log_static(
                path,
                &rerun::SeriesLines::new()
                    .with_names(names.clone())
                    .with_colors(colors.clone()),
            )?;
        }
        for (path, name) in [
            ("metrics/formation_error_m", "formation error (m)"),
            ("metrics/heading_spread_rad", "heading spread (rad)"),
            ("metrics/min_separation_m", "min separation (m)"),
        ] {
            self.rec
                .log_static(path, &rerun::SeriesLines::new().with_names([name]))?;
        }
        Ok(())
    }

    /// Logs one tick of the fleet: one call per entity.
    pub fn log(&mut self, v: &FleetView<'_>) -> Result<(), VizError> {
        if self.ids.as_slice() != v.ids {
            self.reset_for(v.ids)?;
        }
        let rec = &self.rec;
        rec.set_time_sequence("step", v.step as i64);
        rec.set_duration_secs("sim_time", v.t_s.max(0.0));
        let n = v.ids.len();
        let positions: Vec<[f32; 2]> = v.poses.iter().map(|p| xy(p.position_m)).collect();
        let body = self.options.body_radius_m as f32;

        // Colours, labels and radii only when the robots change (they stay in force,
        // latest-at, for the ticks after); positions every tick.
        let styled = std::mem::replace(&mut self.styled, true);
        let robot_colors: Vec<rerun::Color> = match styled {
            true => Vec::new(),
            false => (0..n)
                .map(colors::robot)
                .map(|c| rerun::Color::from_rgb(c[0], c[1], c[2]))
                .collect(),
        };
        let robots = rerun::Points2D::update_fields().with_positions(positions.iter().copied());
        let robots = match styled {
            true => robots,
            false => robots
                .with_radii([body])
                .with_colors(robot_colors.iter().copied())
                .with_labels(v.ids.iter().map(|id| id.to_string())),
        };
        rec.log("world/robots", &robots)?;
        let avoiding: Vec<[f32; 2]> = v
            .commands
            .iter()
            .zip(&positions)
            .filter(|(c, _)| c.mode == Mode::Avoid)
            .map(|(_, p)| *p)
            .collect();
        let yellow = rerun::Color::from_rgb(colors::AVOIDING[0], colors::AVOIDING[1], colors::AVOIDING[2]);
        rec.log(
            "world/avoiding",
            &rerun::Points2D::new(avoiding)
                .with_radii([body * 1.6])
                .with_colors([yellow])
                .with_draw_order(-1.0),
        )?;
        let arrow_m = (2.0 * body).max(0.2);
        let headings = rerun::Arrows2D::update_fields()
            .with_vectors(v.poses.iter().map(|p| {
                let (s, c) = p.heading_rad.sin_cos();
                [c as f32 * arrow_m, s as f32 * arrow_m]
            }))
            .with_origins(positions.iter().copied());
        let headings = match styled {
            true => headings,
            false => headings.with_colors(robot_colors.iter().copied()),
        };
        rec.log("world/headings", &headings)?;
        if !styled || v.step.is_multiple_of(self.options.trail_every_ticks.max(1)) {
            for (trail, p) in self.trails.iter_mut().zip(&positions) {
                if trail.len() == self.options.trail_len.max(1) {
                    trail.pop_front();
                }
                trail.push_back(*p);
            }
            let strips = self.trails.iter().zip(&positions).map(|(t, now)| {
                // Up to where the robot is now, so the trail meets its dot.
                t.iter().copied().chain(std::iter::once(*now)).collect::<Vec<_>>()
            });
            let trails = rerun::LineStrips2D::update_fields().with_strips(strips);
            let trails = match styled {
                true => trails,
                false => trails.with_colors(robot_colors.iter().copied()).with_radii([0.01f32]),
            };
            rec.log("world/trails", &trails)?;
        }
        std::mem::swap(&mut self.links, &mut self.links_before);
        self.links.fill(v.links, n);
        let link = rerun::Color::from_rgb(colors::LINK[0], colors::LINK[1], colors::LINK[2]);
        let segments = rerun::LineStrips2D {
            strips: Some(self.links.strips(&positions)),
            ..rerun::LineStrips2D::update_fields()
        };
        rec.log("world/links", &segments.with_colors([link]).with_radii([0.008f32]))?;
        if v.formation.objective == Objective::Formation && v.formation.offsets_m.len() == n && n > 0 {
            let mean_p = v.poses.iter().fold(nalgebra::Vector2::zeros(), |s, p| s + p.position_m) / n as f64;
            let mean_o = v.formation.offsets_m.iter().sum::<nalgebra::Vector2<f64>>() / n as f64;
            let slot = rerun::Color::from_rgb(colors::SLOT[0], colors::SLOT[1], colors::SLOT[2]);
            rec.log(
                "world/slots",
                &rerun::Points2D::new(v.formation.offsets_m.iter().map(|o| xy(mean_p + (o - mean_o))))
                    .with_radii([body * 0.35])
                    .with_colors([slot])
                    .with_draw_order(-2.0),
            )?;
        } else {
            rec.log("world/slots", &rerun::Points2D::new(Vec::<[f32; 2]>::new()))?;
        }
        if let Some(e) = v.measures.formation_error_m {
            rec.log("metrics/formation_error_m", &rerun::Scalars::single(e))?;
        }
        rec.log(
            "metrics/heading_spread_rad",
            &rerun::Scalars::single(v.measures.heading_spread_rad),
        )?;
        if let Some(d) = v.measures.min_separation_m {
            rec.log("metrics/min_separation_m", &rerun::Scalars::single(d))?;
        }
        rec.log("plots/v_mps", &rerun::Scalars::new(v.commands.iter().map(|c| c.v_mps)))?;
        rec.log(
            "plots/w_radps",
            &rerun::Scalars::new(v.commands.iter().map(|c| c.w_radps)),
        )?;

        let mut events = Vec::new();
        if v.formation.rev != self.rev {
            let kind = match v.formation.objective {
                Objective::Formation => "formation",
                Objective::Heading => "heading-only consensus",
            };
            events.push(format!("formation rev {} ({kind})", v.formation.rev));
            self.rev = v.formation.rev;
            self.formed = false;
        }
        let formed = v.measures.heading_spread_rad < CONVERGED_HEADING_SPREAD_RAD
            && match v.formation.objective {
                Objective::Formation => v
                    .measures
                    .formation_error_m
                    .is_some_and(|e| e < CONVERGED_FORMATION_ERROR_M),
                Objective::Heading => true,
            };
        if formed != self.formed && n > 1 {
            events.push(match formed {
                true => format!(
                    "formed: error {} m, heading spread {:.2} deg",
                    v.measures
                        .formation_error_m
                        .map_or("-".to_owned(), |e| format!("{e:.3}")),
                    v.measures.heading_spread_rad.to_degrees()
                ),
                false => "no longer formed".to_owned(),
            });
            self.formed = formed;
        }
        // Link changes go to their own log: on a switching graph they come every tick
        // and would bury what an operator looks for in the events.
        let (gained, lost) = self.links.changes(&self.links_before);
        let changes = gained.len() + lost.len();
        if changes > 0 {
            let text = if changes <= 12 {
                let name = |i: u32| &v.ids[i as usize];
                let gained = gained.iter().map(|&(i, j)| format!("+{}-{}", name(i), name(j)));
                let lost = lost.iter().map(|&(i, j)| format!("-{}-{}", name(i), name(j)));
                format!("links {}", gained.chain(lost).collect::<Vec<_>>().join(" "))
            } else {
                format!("links: {changes} changed ({} now)", self.links.len())
            };
            rec.log(
                "links",
                &rerun::TextLog::new(text).with_level(rerun::TextLogLevel::DEBUG),
            )?;
        }
        for (i, c) in v.commands.iter().enumerate() {
            let now = c.mode == Mode::Stopped;
            if now != self.stopped[i] {
                events.push(format!("{} {}", v.ids[i], if now { "stopped" } else { "resumed" }));
                self.stopped[i] = now;
            }
        }
        if !events.is_empty() {
            rec.log(
                "events",
                &rerun::TextLog::new(events.join("; ")).with_level(rerun::TextLogLevel::INFO),
            )?;
        }
        Ok(())
    }

    /// Flushes everything logged so far (waiting at most `timeout`); the file is
    /// complete once the logger is dropped.
    pub fn flush(&self, timeout: Duration) -> Result<(), VizError> {
        self.rec
            .flush_with_timeout(timeout)
            .map_err(|e| VizError::Viewer(e.to_string()))
    }
}
