//! # mesh-viz: mesh state in the Rerun viewer
//!
//! This crate will own turning snapshots of a mesh (robots, neighbour edges, formation
//! slots, obstacles, metrics, events) into Rerun entities, and the passive observer that
//! watches a live mesh. It must not know how the snapshots were produced: the
//! simulator and the observer both feed it.
//!
//! Status: not built yet (the viz issue); the workspace member exists so the layout is
//! fixed from the start.
