//! The node runtime: the zenoh and tokio driver of one robot's [`NodeCore`]. Every
//! control period it reads the base's pose, ticks the core, commands the base and
//! publishes the state; between ticks it hands the core what the mesh delivers,
//! commands and liveliness before data (a stop never waits behind a flood of states),
//! and carries out what the core asks at once: halt the base, pass a stop on, query
//! the peers for a formation, answer queries with the formation held.

use crate::RobotId;
use crate::base::Base;
use crate::clock::Clock;
use crate::control::Mode;
use crate::controller::Controller;
pub use crate::core::{EVENT_HISTORY, NodeEvent, NodeOptions, NodeStatus, StateFilter};
use crate::core::{NodeCore, Output};
use crate::inbox::Inbox;
use crate::mesh::{Inbound, MeshError, MeshLink, MeshSettings};
use crate::ros2::face::{Ros2Config, Ros2Face};
use crate::wire;
use std::future::Future;
use std::time::Duration;

/// A shared view of a node's [`NodeStatus`].
pub type StatusHandle = std::sync::Arc<std::sync::Mutex<NodeStatus>>;

/// A range sensor: the robots it sees around a pose (the simulator's stand-in for a
/// lidar). Called once per tick, before the law.
pub type RangeSensor = Box<dyn FnMut(&crate::control::Pose) -> Vec<crate::control::Obstacle> + Send>;

/// One robot on the mesh.
pub struct Node<B: Base, C: Clock> {
    core: NodeCore,
    base: B,
    clock: C,
    link: MeshLink,
    inbound: Inbound,
    sensor: Option<RangeSensor>,
    status: StatusHandle,
    ros2: Option<Ros2Face>,
}

impl<B: Base, C: Clock> Node<B, C> {
    /// Opens a session with `settings` and joins the fleet in a new session epoch.
    /// Until it holds a formation, or while a neighbour holds a newer one, the running
    /// node asks its peers for theirs every [`NodeOptions::formation_query_timeout_s`]
    /// at most.
    pub async fn start(options: NodeOptions, settings: &MeshSettings, base: B, clock: C) -> Result<Self, MeshError> {
        let session = crate::mesh::open(settings).await?;
        Self::start_on(options, session, base, clock).await
    }

    /// As [`Node::start`], on a session already open (one a base also uses, such as a
    /// ROS 2 base's).
    pub async fn start_on(options: NodeOptions, session: zenoh::Session, base: B, clock: C) -> Result<Self, MeshError> {
        let (link, inbound) = MeshLink::join(session, options.fleet, options.id).await?;
        Ok(Self {
            core: NodeCore::new(options, NodeCore::session_now()),
            base,
            clock,
            link,
            inbound,
            sensor: None,
            status: StatusHandle::default(),
            ros2: None,
        })
    }

    /// Shows the robot to ROS 2 tools ([`crate::ros2::face`]): odometry, pose and
    /// transform every tick, in the namespace `config` names or the robot's id.
    pub async fn enable_ros2(&mut self, config: &Ros2Config) -> Result<(), MeshError> {
        let ns = config.namespace_for(&self.core.options().id);
        self.ros2 = Some(Ros2Face::declare(self.link.session(), config, &ns).await?);
        Ok(())
    }

    /// The ROS 2 face, when enabled.
    pub fn ros2(&self) -> Option<&Ros2Face> {
        self.ros2.as_ref()
    }

    /// Installs a filter on received states (the simulator's radio model).
    pub fn set_state_filter(&mut self, filter: StateFilter) {
        self.core.set_state_filter(filter);
    }

    /// Installs a range sensor whose robots count as obstacles.
    pub fn set_range_sensor(&mut self, sensor: RangeSensor) {
        self.sensor = Some(sensor);
    }

    /// The static obstacles this robot knows of.
    pub fn set_static_obstacles(&mut self, obstacles: Vec<crate::control::Obstacle>) {
        self.core.set_static_obstacles(obstacles);
    }

    /// The controller (formation held, neighbour table, last command).
    pub fn controller(&self) -> &Controller {
        self.core.controller()
    }

    /// The inbox (rejection counters).
    pub fn inbox(&self) -> &Inbox {
        self.core.inbox()
    }

    /// Recent events with the time they happened, s.
    pub fn events(&self) -> impl Iterator<Item = &(f64, NodeEvent)> {
        self.core.events()
    }

    /// The neighbours used on the last tick, in id order.
    pub fn neighbours(&self) -> &[RobotId] {
        self.core.neighbours()
    }

    /// A handle on the status this node updates every tick.
    pub fn status_handle(&self) -> StatusHandle {
        self.status.clone()
    }

    /// States dropped by the state filter.
    pub fn filtered_states(&self) -> u64 {
        self.core.filtered_states()
    }

    /// The mesh link.
    pub fn link(&self) -> &MeshLink {
        &self.link
    }

    /// Takes one event from the mesh and carries out what it calls for.
    pub async fn handle(&mut self, incoming: crate::mesh::Incoming) -> Result<(), MeshError> {
        self.core.handle(self.clock.now_s(), incoming);
        self.carry_out().await
    }

    /// Does what the core asks.
    async fn carry_out(&mut self) -> Result<(), MeshError> {
        while let Some(out) = self.core.poll_output() {
            match out {
                Output::Command(c) => self.base.command(c.v_mps, c.w_radps),
                Output::State(m) => self.link.publish_state(wire::encode_state(m.msg())).await?,
                Output::RelayStop(bytes) => self.link.publish_relay_stop(bytes).await?,
                Output::Digest(d) => self.link.publish_digest(wire::encode_digest(&d)).await?,
                Output::QueryFormation => self.link.spawn_formation_query(Duration::from_secs_f64(
                    self.core.options().formation_query_timeout_s.max(0.05),
                )),
                Output::FormationReply(bytes) => self.link.set_formation_reply(bytes),
            }
        }
        Ok(())
    }

    /// One control tick: pose, law, base, state.
    pub async fn tick(&mut self) -> Result<(), MeshError> {
        let now_s = self.clock.now_s();
        let pose = self.base.pose();
        if let (Some(sensor), Some(p)) = (self.sensor.as_mut(), pose.as_ref()) {
            let seen = sensor(p);
            self.core.set_sensed_robots(seen);
        }
        self.core.set_dropped_states(self.link.dropped_data());
        let cmd = self.core.tick(now_s, pose);
        self.base.command(cmd.v_mps, cmd.w_radps);
        if let (Some(face), Some(p)) = (self.ros2.as_mut(), pose.as_ref()) {
            let now_ns = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64);
            face.publish(now_ns, p, cmd.v_mps, cmd.w_radps).await?;
        }
        let status = crate::core::NodeStatus {
            sent_bytes: self.link.sent_bytes(),
            dropped_commands: self.link.dropped_control(),
            ..self.core.status()
        };
        *self.status.lock().unwrap_or_else(|p| p.into_inner()) = status;
        self.carry_out().await
    }

    /// Runs until `shutdown` completes: ticks every control period and handles the
    /// mesh in between, commands before data. On the way out the base is commanded to
    /// stop and the session says goodbye.
    pub async fn run_until(mut self, shutdown: impl Future<Output = ()>) -> Result<(), MeshError> {
        let period = Duration::from_secs_f64(self.core.options().controller.period_s);
        let mut interval = tokio::time::interval(period);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        tokio::pin!(shutdown);
        let result = loop {
            let step = tokio::select! {
                biased;
                _ = &mut shutdown => break Ok(()),
                incoming = self.inbound.control.recv() => match incoming {
                    Some(event) => self.handle(event).await,
                    None => break Ok(()),
                },
                _ = interval.tick() => self.tick().await,
                incoming = self.inbound.data.recv() => match incoming {
                    Some(event) => self.handle(event).await,
                    None => break Ok(()),
                },
            };
            if let Err(e) = step {
                break Err(e);
            }
        };
        self.base.command(0.0, 0.0);
        let closed = self.link.close().await;
        result.and(closed)
    }

    /// The mode of the last command.
    pub fn mode(&self) -> Mode {
        self.core.controller().last_command().mode
    }
}
