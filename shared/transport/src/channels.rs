//! The channels of `spec/cell.md` and their QoS, declared here and nowhere else.
//!
//! The first process to open a service creates it with these values; later openers ask for
//! the same values as minimums, so they always match. Safe overflow is on everywhere: a
//! reader that stops reading (or dies) never blocks a writer; the oldest sample is dropped.

use std::marker::PhantomData;

use copycell_messages::{
    ControlReplyMsg, ControlRequestMsg, ExecutionMsg, Message, PlanMsg, RobotCommandMsg, RobotStateMsg, SceneMsg,
    SupervisorMsg,
};

/// QoS of one pub/sub channel (and the sizes of its paired event service).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    /// Samples kept for late joiners (a restarted reader gets the latest state).
    pub history: usize,
    /// Samples a subscriber can hold before the oldest is dropped.
    pub subscriber_buffer: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    pub safe_overflow: bool,
    /// The subscribers the cell's own processes open on this channel, and the nodes that open
    /// it at all (publishers included). Operator tools ([`crate::tap`]) leave room for twice
    /// as many (each may have a crashed predecessor not cleaned up yet) and take the rest.
    pub cell_readers: usize,
    pub cell_nodes: usize,
    /// The buffer of a tool's subscriber (a recorder), at least `subscriber_buffer`: the
    /// service's maximum. The cell's own subscribers use `subscriber_buffer`.
    pub tap_buffer: usize,
}

impl Qos {
    /// Subscriber slots a tool must leave free.
    pub const fn reserved_subscribers(&self) -> usize {
        2 * self.cell_readers
    }

    /// Node slots a tool must leave free.
    pub const fn reserved_nodes(&self) -> usize {
        2 * self.cell_nodes
    }
}

/// A typed pub/sub channel: its service name, message type and QoS.
pub struct Channel<M: Message> {
    pub name: &'static str,
    pub qos: Qos,
    _message: PhantomData<fn() -> M>,
}

impl<M: Message> Channel<M> {
    pub(crate) const fn new(name: &'static str, qos: Qos) -> Self {
        Channel { name, qos, _message: PhantomData }
    }
}

/// Room for every process, a restarted one whose dead predecessor is not cleaned up yet,
/// and operator tools (status, record, replay) on top.
const PORTS: usize = 8;
const SUBSCRIBERS: usize = 16;
const NODES: usize = 32;

/// `history` and `subscriber_buffer`, for a channel the cell's processes open with
/// `cell_readers` subscribers in `cell_nodes` nodes.
const fn qos(history: usize, subscriber_buffer: usize, cell_readers: usize, cell_nodes: usize) -> Qos {
    Qos {
        history,
        subscriber_buffer,
        max_publishers: PORTS,
        max_subscribers: SUBSCRIBERS,
        max_nodes: NODES,
        safe_overflow: true,
        cell_readers,
        cell_nodes,
        tap_buffer: subscriber_buffer,
    }
}

// Who opens what (the `cell_readers` and `cell_nodes` below):
// - cell/scene: perception writes; planner, motion and the supervisor read.
// - cell/plan: the planner writes; motion and the supervisor read.
// - cell/robot/command: motion writes; the robot side (mock-robot or ur-bridge) reads.
// - cell/robot/state: the robot side writes; motion and the supervisor read.
// - cell/execution: motion writes; the supervisor reads.
// - cell/supervisor: the supervisor writes; each operator command reads (a few at once).

/// Latest scene; a restarted planner gets it from history.
pub const SCENE: Channel<SceneMsg> = Channel::new("cell/scene", qos(1, 4, 3, 4));
/// Latest plan; a restarted motion gets it from history.
pub const PLAN: Channel<PlanMsg> = Channel::new("cell/plan", qos(1, 4, 2, 3));
/// One command in flight, no history: a stale command must never be replayed to a robot.
pub const ROBOT_COMMAND: Channel<RobotCommandMsg> =
    Channel::new("cell/robot/command", Qos { max_subscribers: 8, ..qos(0, 4, 1, 2) });
/// Robot state at 125–500 Hz; readers that fall behind lose the oldest samples. A recorder
/// holds 1 s at 500 Hz, through any stall of this machine seen so far (≤ 170 ms).
pub const ROBOT_STATE: Channel<RobotStateMsg> =
    Channel::new("cell/robot/state", Qos { tap_buffer: 512, ..qos(1, 64, 2, 3) });
pub const EXECUTION: Channel<ExecutionMsg> = Channel::new("cell/execution", qos(1, 32, 1, 2));
pub const SUPERVISOR: Channel<SupervisorMsg> = Channel::new("cell/supervisor", qos(1, 4, 3, 4));

/// Every pub/sub channel, by name, for tools that go through all of them.
pub const NAMES: [&str; 6] =
    [SCENE.name, PLAN.name, ROBOT_COMMAND.name, ROBOT_STATE.name, EXECUTION.name, SUPERVISOR.name];

/// The request/response service of operator commands.
pub struct ControlChannel {
    pub name: &'static str,
    pub max_servers: usize,
    pub max_clients: usize,
    pub max_nodes: usize,
    pub max_active_requests_per_client: usize,
    pub max_response_buffer_size: usize,
    _types: PhantomData<fn() -> (ControlRequestMsg, ControlReplyMsg)>,
}

pub const CONTROL: ControlChannel = ControlChannel {
    name: "cell/control",
    max_servers: SUBSCRIBERS,
    max_clients: PORTS,
    max_nodes: NODES,
    max_active_requests_per_client: 4,
    max_response_buffer_size: SUBSCRIBERS,
    _types: PhantomData,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qos_is_consistent() {
        for (name, q) in [
            (SCENE.name, SCENE.qos),
            (PLAN.name, PLAN.qos),
            (ROBOT_COMMAND.name, ROBOT_COMMAND.qos),
            (ROBOT_STATE.name, ROBOT_STATE.qos),
            (EXECUTION.name, EXECUTION.qos),
            (SUPERVISOR.name, SUPERVISOR.qos),
        ] {
            assert!(q.safe_overflow, "{name}");
            assert!(q.subscriber_buffer >= q.history.max(1), "{name}");
            assert!(q.tap_buffer >= q.subscriber_buffer, "{name}");
            // The cell's processes, twice over, and at least one tool fit.
            assert!(q.max_subscribers > q.reserved_subscribers() + q.cell_readers, "{name}");
            assert!(q.max_nodes > q.reserved_nodes() + q.cell_nodes, "{name}");
        }
        assert_eq!(ROBOT_COMMAND.qos.history, 0);
        assert_eq!(SCENE.qos.history, 1);
    }
}
