//! A generated scenario in robot indices ([`Layout`]) and its translation into the
//! scenario file format, which the sweep both validates (to run it) and dumps.

use crate::scenario::{
    EdgeFile, Edges, FormationFile, Graph, GraphFile, NoiseFile, ObstacleFile, RobotFile, ScenarioFile,
};
use mesh_node::control::{DriveLimits, Gains, Objective};
use nalgebra::Vector2;

/// Control period of every generated scenario, s (the default).
pub const CONTROL_PERIOD_S: f64 = 0.1;
/// Integration step of every generated scenario, s (the default).
pub const INTEGRATION_STEP_S: f64 = 0.01;

/// What a generator decides: everything about a scenario but its name, length and
/// seed. Robots are numbered from 0; their ids are `r1`, `r2`, ….
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Start positions, world frame, m.
    pub starts_m: Vec<Vector2<f64>>,
    /// Start headings, rad.
    pub headings_rad: Vec<f64>,
    /// The graph source.
    pub graph: Graph,
    /// Formations: when each is commanded, s, and every robot's offset, m.
    pub formations: Vec<(f64, Vec<Vector2<f64>>)>,
    /// Static obstacles: centre and radius, m.
    pub obstacles: Vec<(Vector2<f64>, f64)>,
    /// Shape and graph in words, for the file's description.
    pub detail: String,
}

/// The id of robot `index`.
pub fn robot_id(index: usize) -> String {
    format!("r{}", index + 1)
}

fn edge_files(edges: &Edges) -> Vec<EdgeFile> {
    edges.iter().map(|&(a, b)| [robot_id(a), robot_id(b)]).collect()
}

impl Layout {
    /// The scenario file of this layout, with default gains (slots traded when
    /// `trade_slots` says), drive, period and step and no noise.
    pub fn into_file(
        self,
        name: String,
        description: String,
        duration_s: f64,
        seed: u64,
        trade_slots: bool,
    ) -> ScenarioFile {
        let robots = self
            .starts_m
            .iter()
            .zip(&self.headings_rad)
            .enumerate()
            .map(|(i, (p, h))| RobotFile {
                id: robot_id(i),
                x_m: p.x,
                y_m: p.y,
                heading_deg: h.to_degrees(),
            })
            .collect();
        let graph = match &self.graph {
            Graph::Fixed(edges) => GraphFile::Fixed {
                edges: edge_files(edges),
                require_connected: true,
            },
            Graph::Sequence {
                switch_period_s,
                graphs,
            } => GraphFile::Sequence {
                switch_period_s: *switch_period_s,
                graphs: graphs.iter().map(edge_files).collect(),
                require_connected: true,
            },
            Graph::Radio {
                range_m,
                loss_probability,
            } => GraphFile::Radio {
                range_m: *range_m,
                loss_probability: *loss_probability,
            },
        };
        let formations = self
            .formations
            .iter()
            .map(|(at_s, offsets)| FormationFile {
                at_s: *at_s,
                objective: Objective::Formation,
                offsets_m: offsets
                    .iter()
                    .enumerate()
                    .map(|(i, o)| (robot_id(i), [o.x, o.y]))
                    .collect(),
            })
            .collect();
        let obstacles = self
            .obstacles
            .iter()
            .map(|(c, r)| ObstacleFile {
                x_m: c.x,
                y_m: c.y,
                radius_m: *r,
            })
            .collect();
        ScenarioFile {
            name: Some(name),
            description,
            duration_s,
            control_period_s: CONTROL_PERIOD_S,
            integration_step_s: INTEGRATION_STEP_S,
            seed,
            gains: Gains {
                trade_slots,
                ..Gains::default()
            },
            drive: DriveLimits::default(),
            robots,
            graph,
            formations,
            obstacles,
            noise: NoiseFile::default(),
            operator_reach: Vec::new(),
        }
    }
}
