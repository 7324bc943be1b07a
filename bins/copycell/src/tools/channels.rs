//! Every channel of the cell behind one type, for tools that go through all of them
//! (status, record, replay): [`AnyTap`] reads one, [`AnyMessage`] is what it read, and
//! [`AnyPublisher`] writes one from a message's JSON form.

use copycell_messages::json::{from_json, schema, to_json};
use copycell_messages::{
    ExecutionMsg, Header, Message, PlanMsg, RobotCommandMsg, RobotStateMsg, SceneMsg, SupervisorMsg,
};
use copycell_transport::channels::{EXECUTION, NAMES, PLAN, ROBOT_COMMAND, ROBOT_STATE, SCENE, SUPERVISOR};
use copycell_transport::{CellNode, Channel, Publisher, Tap, TapError, TransportError};

/// Runs `$body` with `$t` bound to the inner value of whichever variant `$value` is.
macro_rules! each {
    ($kind:ident, $value:expr, $t:ident => $body:expr) => {
        match $value {
            $kind::Scene($t) => $body,
            $kind::Plan($t) => $body,
            $kind::Command($t) => $body,
            $kind::State($t) => $body,
            $kind::Execution($t) => $body,
            $kind::Supervisor($t) => $body,
        }
    };
}

/// A message type of one of the cell's channels, and its place in the `Any*` enums.
pub trait CellMessage: Message {
    fn any(&self) -> AnyMessage<'_>;
    fn any_tap(tap: Tap<Self>) -> AnyTap;
    fn any_publisher(publisher: Publisher<Self>) -> AnyPublisher;
}

macro_rules! cell_messages {
    ($($t:ty => $v:ident),*) => {
        $(impl CellMessage for $t {
            fn any(&self) -> AnyMessage<'_> {
                AnyMessage::$v(self)
            }
            fn any_tap(tap: Tap<Self>) -> AnyTap {
                AnyTap::$v(tap)
            }
            fn any_publisher(publisher: Publisher<Self>) -> AnyPublisher {
                AnyPublisher::$v(publisher)
            }
        })*
    };
}
cell_messages!(SceneMsg => Scene, PlanMsg => Plan, RobotCommandMsg => Command, RobotStateMsg => State,
               ExecutionMsg => Execution, SupervisorMsg => Supervisor);

/// Something done with a channel, whatever its message type.
trait Visit {
    type Out;
    fn visit<M: CellMessage>(self, channel: &Channel<M>) -> Self::Out;
}

/// Runs `v` on the channel called `name`, if the cell has one.
fn visit<V: Visit>(name: &str, v: V) -> Option<V::Out> {
    Some(match name {
        n if n == SCENE.name => v.visit(&SCENE),
        n if n == PLAN.name => v.visit(&PLAN),
        n if n == ROBOT_COMMAND.name => v.visit(&ROBOT_COMMAND),
        n if n == ROBOT_STATE.name => v.visit(&ROBOT_STATE),
        n if n == EXECUTION.name => v.visit(&EXECUTION),
        n if n == SUPERVISOR.name => v.visit(&SUPERVISOR),
        _ => return None,
    })
}

/// One message read from a channel.
#[derive(Clone, Copy)]
pub enum AnyMessage<'a> {
    Scene(&'a SceneMsg),
    Plan(&'a PlanMsg),
    Command(&'a RobotCommandMsg),
    State(&'a RobotStateMsg),
    Execution(&'a ExecutionMsg),
    Supervisor(&'a SupervisorMsg),
}

impl AnyMessage<'_> {
    pub fn header(&self) -> &Header {
        each!(AnyMessage, self, m => m.header())
    }

    /// The message's JSON form (`copycell_messages::json`).
    pub fn to_json(&self) -> Vec<u8> {
        each!(AnyMessage, self, m => to_json(*m))
    }
}

/// What a tap handed over: the message and when it arrived.
pub struct Arrival<'a> {
    pub channel: &'static str,
    pub message: AnyMessage<'a>,
    /// `CLOCK_MONOTONIC` ns.
    pub received_ns: u64,
    pub from_history: bool,
    pub latency_ns: Option<u64>,
}

/// A tap on one of the cell's channels.
pub enum AnyTap {
    Scene(Tap<SceneMsg>),
    Plan(Tap<PlanMsg>),
    Command(Tap<RobotCommandMsg>),
    State(Tap<RobotStateMsg>),
    Execution(Tap<ExecutionMsg>),
    Supervisor(Tap<SupervisorMsg>),
}

impl AnyTap {
    /// Taps the channel `name` (one of [`NAMES`]).
    pub fn open(node: &CellNode, name: &str) -> Option<Result<AnyTap, TapError>> {
        struct Open<'a>(&'a CellNode);
        impl Visit for Open<'_> {
            type Out = Result<AnyTap, TapError>;
            fn visit<M: CellMessage>(self, channel: &Channel<M>) -> Self::Out {
                self.0.tap(channel).map(M::any_tap)
            }
        }
        visit(name, Open(node))
    }

    /// Taps every channel; a channel that cannot be tapped comes with the reason.
    pub fn open_all(node: &CellNode) -> Vec<(&'static str, Result<AnyTap, TapError>)> {
        NAMES.iter().filter_map(|name| AnyTap::open(node, name).map(|t| (*name, t))).collect()
    }

    /// Hands every pending message to `sink`; returns how many there were.
    pub fn drain(&mut self, sink: &mut dyn FnMut(Arrival<'_>)) -> Result<usize, TapError> {
        each!(AnyTap, self, tap => {
            let mut n = 0;
            while let Some(m) = tap.receive()? {
                n += 1;
                sink(Arrival {
                    channel: tap.channel(),
                    message: m.any(),
                    received_ns: m.received_ns,
                    from_history: m.from_history,
                    latency_ns: m.latency_ns(),
                });
            }
            Ok(n)
        })
    }

    pub fn publishers(&self) -> usize {
        each!(AnyTap, self, t => t.publishers())
    }

    pub fn subscribers(&self) -> usize {
        each!(AnyTap, self, t => t.subscribers())
    }
}

/// The message type of a channel, as recordings name it: its `#[type_name]`, schema version
/// and JSON schema.
pub struct MessageType {
    pub type_name: &'static str,
    pub schema_version: u32,
    pub json_schema: Vec<u8>,
}

/// The message type of channel `name`.
pub fn message_type(name: &str) -> Option<MessageType> {
    struct TypeOf;
    impl Visit for TypeOf {
        type Out = MessageType;
        fn visit<M: CellMessage>(self, _: &Channel<M>) -> MessageType {
            MessageType {
                type_name: core::any::type_name::<M>().rsplit("::").next().unwrap_or("message"),
                schema_version: M::SCHEMA_VERSION,
                json_schema: schema::<M>(),
            }
        }
    }
    visit(name, TypeOf)
}

/// A publisher on one of the cell's channels, fed with messages' JSON forms (replay).
pub enum AnyPublisher {
    Scene(Publisher<SceneMsg>),
    Plan(Publisher<PlanMsg>),
    Command(Publisher<RobotCommandMsg>),
    State(Publisher<RobotStateMsg>),
    Execution(Publisher<ExecutionMsg>),
    Supervisor(Publisher<SupervisorMsg>),
}

/// Why a recorded message could not be published again.
#[derive(Debug, thiserror::Error)]
pub enum RepublishError {
    #[error("not a message of this channel: {0}")]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Transport(#[from] TransportError),
}

impl AnyPublisher {
    pub fn open(node: &CellNode, name: &str) -> Option<Result<AnyPublisher, TransportError>> {
        struct Open<'a>(&'a CellNode);
        impl Visit for Open<'_> {
            type Out = Result<AnyPublisher, TransportError>;
            fn visit<M: CellMessage>(self, channel: &Channel<M>) -> Self::Out {
                self.0.publisher(channel).map(M::any_publisher)
            }
        }
        visit(name, Open(node))
    }

    /// Publishes the message whose JSON form is `json`, with a fresh header.
    pub fn publish_json(&mut self, json: &[u8]) -> Result<(), RepublishError> {
        each!(AnyPublisher, self, p => {
            let message = from_json(json)?;
            p.publish(|m| {
                *m = *message;
                Ok::<_, std::convert::Infallible>(())
            })
            .map_err(|e| match e {
                copycell_transport::PublishError::Transport(t) => RepublishError::Transport(t),
                copycell_transport::PublishError::Fill(never) => match never {},
            })?;
            Ok(())
        })
    }

    /// Hands the history to subscribers that joined (call it on a timer).
    pub fn maintain(&mut self) -> Result<(), TransportError> {
        each!(AnyPublisher, self, p => p.maintain())
    }
}
