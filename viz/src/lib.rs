//! # mesh-viz: mesh state in the Rerun viewer
//!
//! This crate owns turning views of a fleet ([`mesh_node::fleet::FleetView`]) into Rerun
//! entities ([`logger::MeshLogger`]), the default layout a newcomer sees
//! ([`blueprint::send_default`]), where a recording goes ([`sink::Output`]), and the
//! passive `mesh-viz` observer that watches a live mesh, and the same views as an MCAP
//! file of ROS 2 messages ([`mcap_log::McapLog`]). It must not know how the
//! views were produced: the simulator and the observer both feed it.
//!
//! Entities (one batched call per entity per tick, never one per robot; colours, labels
//! and radii only when the robots change, since they stay in force for later ticks):
//!
//! | path | what |
//! | --- | --- |
//! | `world/robots` | robot positions, one colour per robot, ids as labels |
//! | `world/avoiding` | the robots in avoidance mode, highlighted in yellow |
//! | `world/headings` | heading arrows |
//! | `world/trails` | bounded trails, sampled and logged every `trail_every_ticks` |
//! | `world/links` | neighbour edges as they switch |
//! | `world/slots` | the formation's target slots (translation-aligned, as the formation error) |
//! | `world/obstacles` | static obstacles (static) |
//! | `metrics/formation_error_m`, `metrics/heading_spread_rad`, `metrics/min_separation_m` | fleet metrics |
//! | `plots/v_mps`, `plots/w_radps` | every robot's commanded speeds, one series per robot |
//! | `events` | formation switches, the fleet formed (or no longer), stop and resume, joins and leaves, rejections |
//! | `links` | neighbour links gained and lost (DEBUG: on a switching graph, every tick) |
//!
//! Timelines: `sim_time` (seconds) and `step` (control ticks).

pub mod blueprint;
pub mod colors;
pub mod links;
pub mod logger;
pub mod mcap_log;
pub mod observer;
pub mod sink;

pub use logger::{MeshLogger, VizError};

/// Something that takes one fleet view after another: the Rerun logger
/// ([`MeshLogger`]), the MCAP log ([`mcap_log::McapLog`]).
pub trait ViewSink {
    /// Takes the view of one tick.
    fn log(&mut self, view: &mesh_node::fleet::FleetView<'_>) -> Result<(), VizError>;
}

impl ViewSink for MeshLogger {
    fn log(&mut self, view: &mesh_node::fleet::FleetView<'_>) -> Result<(), VizError> {
        MeshLogger::log(self, view)
    }
}

impl ViewSink for mcap_log::McapLog {
    fn log(&mut self, view: &mesh_node::fleet::FleetView<'_>) -> Result<(), VizError> {
        mcap_log::McapLog::log(self, view)
    }
}
