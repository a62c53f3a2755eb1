//! Scenarios as TOML: the raw file format (every field documented in
//! `docs/scenarios.md`), and its validation into a [`Scenario`] the simulator runs.
//!
//! Parsing rejects unknown fields and wrong types (the TOML error names the field and
//! its line); validation rejects values out of range with the field's path, e.g.
//! `obstacles[1].radius_m: must be positive, got -0.5`.

use mesh_node::RobotId;
use mesh_node::control::{DriveLimits, Gains, Objective};
use nalgebra::Vector2;
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The scenario the README's main command runs when none is given.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../scenarios/paper-fig4.toml");
/// The name of the embedded default scenario.
pub const DEFAULT_SCENARIO_NAME: &str = "paper-fig4";

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not valid TOML, an unknown field, or a wrong type.
    #[error("{0}")]
    Parse(#[from] toml::de::Error),
    /// A field out of range or inconsistent with the others.
    #[error("{field}: {reason}")]
    Invalid {
        /// The field's path in the file, e.g. `robots[2].id`.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name used in reports; default: the file's stem.
    pub name: Option<String>,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Simulated time to run, s. Default 60.
    #[serde(default = "default_duration_s")]
    pub duration_s: f64,
    /// Control period, s. Default 0.1 (10 Hz).
    #[serde(default = "default_control_period_s")]
    pub control_period_s: f64,
    /// Integration step of the unicycles, s; at most the control period. Default 0.01.
    #[serde(default = "default_integration_step_s")]
    pub integration_step_s: f64,
    /// Seed for pose noise and radio loss. Default 0.
    #[serde(default)]
    pub seed: u64,
    /// The law's gains and radii (see `mesh_node::control::Gains`).
    #[serde(default)]
    pub gains: Gains,
    /// Wheel base and wheel speed limit of every robot.
    #[serde(default)]
    pub drive: DriveLimits,
    /// The robots and their start poses.
    pub robots: Vec<RobotFile>,
    /// Who talks to whom.
    pub graph: GraphFile,
    /// Formations in force from given times; the first must start at 0.
    pub formations: Vec<FormationFile>,
    /// Static circular obstacles.
    #[serde(default)]
    pub obstacles: Vec<ObstacleFile>,
    /// Seeded noise on the poses robots measure.
    #[serde(default)]
    pub noise: NoiseFile,
    /// The robots the operator's formations reach directly; the others get them robot
    /// to robot, over the graph. Default: every robot.
    #[serde(default)]
    pub operator_reach: Vec<String>,
}

fn default_duration_s() -> f64 {
    60.0
}
fn default_control_period_s() -> f64 {
    0.1
}
fn default_integration_step_s() -> f64 {
    0.01
}

/// One robot.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    /// Its id, `[A-Za-z0-9_-]{1,32}`, unique.
    pub id: String,
    /// Start x, m, world frame.
    pub x_m: f64,
    /// Start y, m, world frame.
    pub y_m: f64,
    /// Start heading, degrees, counter-clockwise from +x. Default 0.
    #[serde(default)]
    pub heading_deg: f64,
}

/// An undirected edge between two robot ids.
pub type EdgeFile = [String; 2];

/// The graph source.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum GraphFile {
    /// The same edges all the time.
    Fixed {
        /// Undirected edges.
        edges: Vec<EdgeFile>,
        /// Reject the file if the graph is not connected. Default true.
        #[serde(default = "yes")]
        require_connected: bool,
    },
    /// A cycle of graphs, each held for `switch_period_s`.
    Sequence {
        /// How long each graph holds, s.
        switch_period_s: f64,
        /// The graphs, in order; after the last comes the first again.
        graphs: Vec<Vec<EdgeFile>>,
        /// Reject the file if the union of the graphs is not connected. Default true.
        #[serde(default = "yes")]
        require_connected: bool,
    },
    /// An edge while two robots are within `range_m`; each state message is lost with
    /// `loss_probability` (seeded).
    Radio {
        /// Radio range, m.
        range_m: f64,
        /// Chance that one state message is lost, in [0, 1). Default 0.
        #[serde(default)]
        loss_probability: f64,
    },
}

fn yes() -> bool {
    true
}

/// A formation in force from `at_s`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationFile {
    /// When it is commanded, s.
    pub at_s: f64,
    /// `"formation"` (default) or `"heading"` (heading-only consensus).
    #[serde(default)]
    pub objective: Objective,
    /// Offset of every robot from the formation's reference point, `[x, y]` m, world
    /// frame. Required (for every robot) with the `formation` objective.
    #[serde(default)]
    pub offsets_m: BTreeMap<String, [f64; 2]>,
}

/// A static circular obstacle.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleFile {
    /// Centre x, m.
    pub x_m: f64,
    /// Centre y, m.
    pub y_m: f64,
    /// Radius, m, > 0.
    pub radius_m: f64,
}

/// Gaussian noise on measured poses; zero by default.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseFile {
    /// Standard deviation of x and y, m.
    #[serde(default)]
    pub position_stddev_m: f64,
    /// Standard deviation of the heading, rad.
    #[serde(default)]
    pub heading_stddev_rad: f64,
}

/// A validated robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// Id.
    pub id: RobotId,
    /// Start position, m.
    pub start_m: Vector2<f64>,
    /// Start heading, rad.
    pub start_heading_rad: f64,
}

/// Edges as robot indices, each pair once with the smaller index first.
pub type Edges = Vec<(usize, usize)>;

/// A validated graph source.
#[derive(Debug, Clone, PartialEq)]
pub enum Graph {
    /// Fixed edges.
    Fixed(Edges),
    /// A cycle of graphs.
    Sequence {
        /// How long each holds, s.
        switch_period_s: f64,
        /// The graphs.
        graphs: Vec<Edges>,
    },
    /// Radio range with loss.
    Radio {
        /// Range, m.
        range_m: f64,
        /// Loss probability per state message.
        loss_probability: f64,
    },
}

/// A validated formation.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationChange {
    /// When, s.
    pub at_s: f64,
    /// Objective.
    pub objective: Objective,
    /// Offsets by robot index (zeros for the heading objective).
    pub offsets_m: Vec<Vector2<f64>>,
}

/// A scenario ready to run.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name for reports.
    pub name: String,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Control period, s.
    pub control_period_s: f64,
    /// Integration step, s.
    pub integration_step_s: f64,
    /// Seed.
    pub seed: u64,
    /// Gains.
    pub gains: Gains,
    /// Drive limits.
    pub drive: DriveLimits,
    /// Robots, in file order.
    pub robots: Vec<Robot>,
    /// Graph source.
    pub graph: Graph,
    /// Formations, by time.
    pub formations: Vec<FormationChange>,
    /// Static obstacles: centre and radius, m.
    pub obstacles: Vec<(Vector2<f64>, f64)>,
    /// Position noise, m.
    pub position_stddev_m: f64,
    /// Heading noise, rad.
    pub heading_stddev_rad: f64,
    /// Indices of the robots the operator's formations reach directly; `None`: all.
    pub operator_reach: Option<Vec<usize>>,
}

fn finite(field: &str, value: f64) -> Result<f64, ScenarioError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(invalid(field, format!("must be finite, got {value}")))
    }
}

fn positive(field: &str, value: f64) -> Result<f64, ScenarioError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(invalid(field, format!("must be positive, got {value}")))
    }
}

fn non_negative(field: &str, value: f64) -> Result<f64, ScenarioError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(invalid(field, format!("must be >= 0, got {value}")))
    }
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Self::parse(&text, &stem)
    }

    /// The embedded default scenario.
    pub fn default_scenario() -> Result<Self, ScenarioError> {
        Self::parse(DEFAULT_SCENARIO_TOML, DEFAULT_SCENARIO_NAME)
    }

    /// Parses and validates TOML text; `default_name` is used when the file has none.
    pub fn parse(text: &str, default_name: &str) -> Result<Self, ScenarioError> {
        let file: ScenarioFile = toml::from_str(text)?;
        file.validate(default_name)
    }
}

impl ScenarioFile {
    /// Validates into a runnable scenario.
    pub fn validate(self, default_name: &str) -> Result<Scenario, ScenarioError> {
        let duration_s = positive("duration_s", self.duration_s)?;
        let control_period_s = positive("control_period_s", self.control_period_s)?;
        let integration_step_s = positive("integration_step_s", self.integration_step_s)?;
        if integration_step_s > control_period_s {
            return Err(invalid(
                "integration_step_s",
                format!("must not exceed control_period_s ({control_period_s}), got {integration_step_s}"),
            ));
        }
        self.gains
            .validate()
            .map_err(|e| invalid(format!("gains.{}", e.field), e.reason))?;
        self.drive
            .validate()
            .map_err(|e| invalid(format!("drive.{}", e.field), e.reason))?;

        if self.robots.is_empty() {
            return Err(invalid("robots", "a scenario needs at least one robot"));
        }
        let mut index: BTreeMap<RobotId, usize> = BTreeMap::new();
        let mut robots = Vec::with_capacity(self.robots.len());
        for (i, r) in self.robots.iter().enumerate() {
            let id = RobotId::new(&r.id).map_err(|e| invalid(format!("robots[{i}].id"), e.to_string()))?;
            if index.insert(id, i).is_some() {
                return Err(invalid(format!("robots[{i}].id"), format!("duplicate id {:?}", r.id)));
            }
            let x = finite(&format!("robots[{i}].x_m"), r.x_m)?;
            let y = finite(&format!("robots[{i}].y_m"), r.y_m)?;
            let h = finite(&format!("robots[{i}].heading_deg"), r.heading_deg)?;
            robots.push(Robot {
                id,
                start_m: Vector2::new(x, y),
                start_heading_rad: mesh_node::control::angle::wrap(h.to_radians()),
            });
        }
        let edges = |field: &str, list: &[EdgeFile]| -> Result<Edges, ScenarioError> {
            let mut out = BTreeSet::new();
            for (k, [a, b]) in list.iter().enumerate() {
                let find = |name: &String, side: usize| {
                    RobotId::new(name)
                        .ok()
                        .and_then(|id| index.get(&id).copied())
                        .ok_or_else(|| invalid(format!("{field}[{k}][{side}]"), format!("no robot has id {name:?}")))
                };
                let (i, j) = (find(a, 0)?, find(b, 1)?);
                if i == j {
                    return Err(invalid(
                        format!("{field}[{k}]"),
                        format!("an edge from {a:?} to itself"),
                    ));
                }
                out.insert((i.min(j), i.max(j)));
            }
            Ok(out.into_iter().collect())
        };
        let graph = match &self.graph {
            GraphFile::Fixed {
                edges: list,
                require_connected,
            } => {
                let e = edges("graph.edges", list)?;
                if *require_connected {
                    check_connected("graph.edges", robots.len(), &e, &robots)?;
                }
                Graph::Fixed(e)
            }
            GraphFile::Sequence {
                switch_period_s,
                graphs,
                require_connected,
            } => {
                let switch_period_s = positive("graph.switch_period_s", *switch_period_s)?;
                if graphs.is_empty() {
                    return Err(invalid("graph.graphs", "a sequence needs at least one graph"));
                }
                let graphs = graphs
                    .iter()
                    .enumerate()
                    .map(|(g, list)| edges(&format!("graph.graphs[{g}]"), list))
                    .collect::<Result<Vec<_>, _>>()?;
                if *require_connected {
                    let union: Edges = graphs
                        .iter()
                        .flatten()
                        .copied()
                        .collect::<BTreeSet<_>>()
                        .into_iter()
                        .collect();
                    check_connected("graph.graphs", robots.len(), &union, &robots)?;
                }
                Graph::Sequence {
                    switch_period_s,
                    graphs,
                }
            }
            GraphFile::Radio {
                range_m,
                loss_probability,
            } => {
                let range_m = positive("graph.range_m", *range_m)?;
                let loss_probability = non_negative("graph.loss_probability", *loss_probability)?;
                if loss_probability >= 1.0 {
                    return Err(invalid(
                        "graph.loss_probability",
                        format!("must be below 1, got {loss_probability}"),
                    ));
                }
                Graph::Radio {
                    range_m,
                    loss_probability,
                }
            }
        };

        if self.formations.is_empty() {
            return Err(invalid("formations", "a scenario needs at least one formation"));
        }
        let mut formations = Vec::with_capacity(self.formations.len());
        for (k, f) in self.formations.iter().enumerate() {
            let at_s = non_negative(&format!("formations[{k}].at_s"), f.at_s)?;
            if k == 0 && at_s != 0.0 {
                return Err(invalid(
                    "formations[0].at_s",
                    format!("the first formation must start at 0, got {at_s}"),
                ));
            }
            if let Some(prev) = formations.last().map(|p: &FormationChange| p.at_s)
                && at_s <= prev
            {
                return Err(invalid(
                    format!("formations[{k}].at_s"),
                    format!("must be later than {prev}, got {at_s}"),
                ));
            }
            let mut offsets_m = vec![Vector2::zeros(); robots.len()];
            for (name, [x, y]) in &f.offsets_m {
                let field = format!("formations[{k}].offsets_m.{name}");
                let i = RobotId::new(name)
                    .ok()
                    .and_then(|id| index.get(&id).copied())
                    .ok_or_else(|| invalid(&field, format!("no robot has id {name:?}")))?;
                offsets_m[i] = Vector2::new(finite(&field, *x)?, finite(&field, *y)?);
            }
            if f.objective == Objective::Formation {
                if let Some(missing) = robots.iter().find(|r| !f.offsets_m.contains_key(r.id.as_str())) {
                    return Err(invalid(
                        format!("formations[{k}].offsets_m"),
                        format!("robot {:?} has no offset", missing.id.as_str()),
                    ));
                }
            } else if !f.offsets_m.is_empty() {
                return Err(invalid(
                    format!("formations[{k}].offsets_m"),
                    "the heading objective takes no offsets",
                ));
            }
            formations.push(FormationChange {
                at_s,
                objective: f.objective,
                offsets_m,
            });
        }

        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        for (k, o) in self.obstacles.iter().enumerate() {
            let x = finite(&format!("obstacles[{k}].x_m"), o.x_m)?;
            let y = finite(&format!("obstacles[{k}].y_m"), o.y_m)?;
            let r = positive(&format!("obstacles[{k}].radius_m"), o.radius_m)?;
            obstacles.push((Vector2::new(x, y), r));
        }
        // Robots on a radio keep their links within its range unless told otherwise.
        let mut gains = self.gains;
        if let Graph::Radio { range_m, .. } = graph
            && gains.link_range_m.is_none()
            && range_m > gains.link_margin_m
        {
            gains.link_range_m = Some(range_m);
        }
        let mut reach = Vec::new();
        for (k, name) in self.operator_reach.iter().enumerate() {
            let i = RobotId::new(name)
                .ok()
                .and_then(|id| index.get(&id).copied())
                .ok_or_else(|| invalid(format!("operator_reach[{k}]"), format!("no robot has id {name:?}")))?;
            reach.push(i);
        }
        Ok(Scenario {
            name: self.name.unwrap_or_else(|| default_name.to_owned()),
            duration_s,
            control_period_s,
            integration_step_s,
            seed: self.seed,
            gains,
            drive: self.drive,
            robots,
            graph,
            formations,
            obstacles,
            position_stddev_m: non_negative("noise.position_stddev_m", self.noise.position_stddev_m)?,
            heading_stddev_rad: non_negative("noise.heading_stddev_rad", self.noise.heading_stddev_rad)?,
            operator_reach: (!reach.is_empty()).then_some(reach),
        })
    }
}

fn check_connected(field: &str, n: usize, edges: &Edges, robots: &[Robot]) -> Result<(), ScenarioError> {
    let mut adj = vec![Vec::new(); n];
    for &(a, b) in edges {
        adj[a].push(b);
        adj[b].push(a);
    }
    let mut seen = vec![false; n];
    let mut stack = vec![0usize];
    seen[0] = true;
    while let Some(i) = stack.pop() {
        for &j in &adj[i] {
            if !seen[j] {
                seen[j] = true;
                stack.push(j);
            }
        }
    }
    match seen.iter().position(|s| !s) {
        None => Ok(()),
        Some(cut) => Err(invalid(
            field,
            format!(
                "the graph is not connected: {:?} cannot reach {:?} (set require_connected = false to allow it)",
                robots[cut].id.as_str(),
                robots[0].id.as_str()
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
        [graph]
        kind = "fixed"
        edges = [["a", "b"]]
        [[robots]]
        id = "a"
        x_m = 0.0
        y_m = 0.0
        [[robots]]
        id = "b"
        x_m = 1.0
        y_m = 0.0
        [[formations]]
        at_s = 0.0
        offsets_m = { a = [0.0, 0.0], b = [1.0, 0.0] }
    "#;

    fn error_of(text: &str) -> String {
        match Scenario::parse(text, "t") {
            Ok(_) => panic!("accepted:\n{text}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn the_good_file_loads_with_defaults() {
        let s = Scenario::parse(GOOD, "t").unwrap();
        assert_eq!(s.name, "t");
        assert_eq!(s.duration_s, 60.0);
        assert_eq!(s.graph, Graph::Fixed(vec![(0, 1)]));
        assert_eq!(s.gains, Gains::default());
    }

    #[test]
    fn shipped_scenarios_and_the_default_load() {
        Scenario::default_scenario().unwrap();
        // The checkout being tested (cargo sets this when it runs the test), not the one
        // this was compiled in: a shared target dir may reuse another checkout's build.
        let crate_dir = std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into());
        let dir = Path::new(&crate_dir).join("../scenarios");
        let mut n = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            n += 1;
        }
        assert!(n >= 4);
    }

    #[test]
    fn unknown_fields_are_named() {
        let e = error_of(&GOOD.replace("x_m = 1.0", "x_m = 1.0\nspeed = 3"));
        assert!(e.contains("unknown field `speed`"), "{e}");
        let e = error_of(&format!("durration_s = 5\n{GOOD}"));
        assert!(e.contains("durration_s"), "{e}");
        let e = error_of(&GOOD.replace("[graph]", "[gains]\nk_z = 1.0\n[graph]"));
        assert!(e.contains("k_z"), "{e}");
    }

    #[test]
    fn wrong_types_are_named() {
        let e = error_of(&GOOD.replace("x_m = 1.0", "x_m = \"one\""));
        assert!(e.contains("x_m") || e.contains("line"), "{e}");
    }

    #[test]
    fn negative_radius_is_named() {
        let e = error_of(&format!(
            "{GOOD}\n[[obstacles]]\nx_m = 0.0\ny_m = 3.0\nradius_m = 1.0\n[[obstacles]]\nx_m = 0.0\ny_m = 3.0\nradius_m = -0.5\n"
        ));
        assert_eq!(e, "obstacles[1].radius_m: must be positive, got -0.5");
        let e = error_of(&GOOD.replace("[graph]", "[gains]\nsensing_radius_m = -2.0\n[graph]"));
        assert!(e.starts_with("gains.sensing_radius_m:"), "{e}");
    }

    #[test]
    fn a_disconnected_fixed_graph_is_refused_unless_allowed() {
        let three = GOOD
            .replace(
                "[[formations]]",
                "[[robots]]\nid = \"c\"\nx_m = 3.0\ny_m = 0.0\n[[formations]]",
            )
            .replace("b = [1.0, 0.0] }", "b = [1.0, 0.0], c = [2.0, 0.0] }");
        let e = error_of(&three);
        assert!(e.starts_with("graph.edges: the graph is not connected"), "{e}");
        assert!(e.contains("\"c\""), "names the unreachable robot: {e}");
        let allowed = three.replace(
            "edges = [[\"a\", \"b\"]]",
            "edges = [[\"a\", \"b\"]]\nrequire_connected = false",
        );
        Scenario::parse(&allowed, "t").unwrap();
    }

    #[test]
    fn duplicate_and_bad_ids_are_named() {
        let e = error_of(&GOOD.replace("id = \"b\"", "id = \"a\""));
        assert_eq!(e, "robots[1].id: duplicate id \"a\"");
        let e = error_of(&GOOD.replace("id = \"b\"", "id = \"b/2\""));
        assert!(e.starts_with("robots[1].id:"), "{e}");
        let e = error_of(&GOOD.replace("[\"a\", \"b\"]", "[\"a\", \"zz\"]"));
        assert_eq!(e, "graph.edges[0][1]: no robot has id \"zz\"");
    }

    #[test]
    fn formations_must_place_every_robot_and_start_at_zero() {
        let e = error_of(&GOOD.replace(", b = [1.0, 0.0]", ""));
        assert_eq!(e, "formations[0].offsets_m: robot \"b\" has no offset");
        let e = error_of(&GOOD.replace("at_s = 0.0", "at_s = 2.0"));
        assert!(e.starts_with("formations[0].at_s:"), "{e}");
    }

    #[test]
    fn integration_step_cannot_exceed_the_control_period() {
        let e = error_of(&format!("integration_step_s = 0.5\n{GOOD}"));
        assert!(e.starts_with("integration_step_s:"), "{e}");
    }
}
