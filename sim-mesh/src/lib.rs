//! # sim-mesh: the simulated fleet
//!
//! This crate owns a world of simulated unicycles and the scenarios that describe it
//! (TOML, see `docs/scenarios.md`): start poses, a graph source (fixed edges, a
//! switching sequence, or radio range with loss), formation changes, static obstacles
//! and pose noise. Its lockstep runner drives one `mesh_node::Controller` per robot,
//! the very code a robot runs, feeding each neighbour table from the graph source
//! instead of zenoh, and reports the fleet metrics that `mesh_node::metrics` defines.
//!
//! It must not know how a node talks to the network or how a run is drawn.

pub mod bench;
pub mod graph;
pub mod memory;
pub mod mesh_bench;
pub mod mesh_run;
pub mod metrics;
pub mod observers;
pub mod radio;
pub mod report;
pub mod run;
pub mod scenario;
pub mod soak;
pub mod sweep;
pub mod trace;
pub mod workers;

pub use report::Report;
pub use run::{Delivery, NoObserver, RunOptions, TickObserver, TickView, run, run_with};
pub use scenario::{Scenario, ScenarioError};
