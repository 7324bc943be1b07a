//! The bridge's one RTDE connection to the controller: what it asks for (the output fields
//! of a [`Sample`], the register frame, and the tool outputs when the gripper hangs on
//! them), the handshake over TCP with timeouts, and each data package read as a typed
//! [`Sample`]. A package that does not decode, or a field of the wrong type, is an error:
//! the caller closes the connection and reconnects. So is a controller silent for the
//! timeout, unless the timeout itself came late: then this process was held up (the machine
//! stalled it, and on a shared machine the controller's stream with it), and the controller
//! gets one more timeout.

use std::net::TcpStream;
use std::time::{Duration, Instant};

use copycell_model::JointVector;
use copycell_rtde::Value;
use copycell_rtde::registers::{Frame, INPUTS, OUTPUTS, ScriptState, script_status};

use crate::rtde_client::{Client, ClientError, Connected, Setup};

/// The output fields, in the order [`Sample::from_values`] reads them; the script's two
/// acknowledgement registers come last.
pub const SAMPLE_FIELDS: [&str; 8] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "actual_digital_output_bits",
];

/// The tool digital outputs' input recipe (the gripper on `tool_output`).
pub const TOOL_OUTPUTS: [&str; 2] = ["tool_digital_output_mask", "tool_digital_output"];

/// `runtime_state` while a program plays.
pub const PLAYING: u32 = 2;

/// One data package from the controller.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// The controller's clock (s).
    pub timestamp: f64,
    pub q: JointVector,
    pub qd: JointVector,
    /// The TCP, which the control program sets to the flange: UR's pose vector.
    pub tcp: [f64; 6],
    pub robot_mode: i32,
    pub safety_mode: i32,
    pub runtime_state: u32,
    /// Digital outputs; the tool outputs are bits 16 and 17.
    pub digital_outputs: u64,
    /// The last frame sequence number the script applied, its state (`None`: a value our
    /// script never writes) and its program id.
    pub acked: i32,
    pub script: Option<ScriptState>,
    pub program: i32,
}

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot reach the controller at {address}: {source}")]
    Connect { address: String, source: std::io::Error },
    #[error("RTDE: {0}")]
    Rtde(#[from] ClientError),
    #[error("output field `{0}` has the wrong type")]
    Field(&'static str),
    #[error("the script's registers: {0}")]
    Registers(#[from] copycell_rtde::registers::RegisterError),
}

impl Sample {
    /// A sample from the values of the output recipe ([`SAMPLE_FIELDS`] then [`OUTPUTS`]).
    pub fn from_values(v: &[Value]) -> Result<Sample, LinkError> {
        let f = |i: usize| SAMPLE_FIELDS[i];
        let six = |i: usize| match v.get(i) {
            Some(Value::Vector6d(x)) => Ok(*x),
            _ => Err(LinkError::Field(f(i))),
        };
        let int = |i: usize| match v.get(i) {
            Some(Value::Int32(x)) => Ok(*x),
            _ => Err(LinkError::Field(f(i))),
        };
        let Some(Value::Double(timestamp)) = v.first() else { return Err(LinkError::Field(f(0))) };
        let Some(Value::Uint32(runtime_state)) = v.get(6) else { return Err(LinkError::Field(f(6))) };
        let Some(Value::Uint64(digital_outputs)) = v.get(7) else { return Err(LinkError::Field(f(7))) };
        let n = SAMPLE_FIELDS.len();
        let status = script_status(v.get(n..).unwrap_or_default())?;
        Ok(Sample {
            timestamp: *timestamp,
            q: JointVector::from(six(1)?),
            qd: JointVector::from(six(2)?),
            tcp: six(3)?,
            robot_mode: int(4)?,
            safety_mode: int(5)?,
            runtime_state: *runtime_state,
            digital_outputs: *digital_outputs,
            acked: status.acked,
            script: status.state,
            program: status.program,
        })
    }

    /// Whether the control program plays.
    pub fn program_running(&self) -> bool {
        self.runtime_state == PLAYING
    }
}

/// A read that ends this much later than its timeout was held up in this process: a timeout
/// fires within a kernel tick (4 ms) or two.
const HELD_UP: Duration = Duration::from_millis(10);

/// Whether `e`, `waited` after a read with `timeout` began, is that timeout fired later than
/// [`HELD_UP`] past it: then how long the read waited, and the timeout.
pub fn late_timeout(e: &std::io::Error, waited: Duration, timeout: Option<Duration>) -> Option<(Duration, Duration)> {
    use std::io::ErrorKind::{TimedOut, WouldBlock};
    let timed_out = matches!(e.kind(), WouldBlock | TimedOut);
    timeout.filter(|t| timed_out && waited > *t + HELD_UP).map(|t| (waited, t))
}

/// A connection through its handshake.
pub struct Link {
    client: Client<TcpStream>,
    /// The same socket, for its timeout.
    socket: TcpStream,
    pub connected: Connected,
    tool_outputs: bool,
}

impl Link {
    /// Connects to `address`, negotiates, and starts streaming at the controller's own rate
    /// (or `frequency`). With `tool_outputs`, a second input recipe drives the tool outputs.
    /// A controller silent for `timeout` is an error.
    pub fn connect(
        address: &str,
        frequency: Option<f64>,
        tool_outputs: bool,
        timeout: Duration,
    ) -> Result<Link, LinkError> {
        let stream = crate::tcp::connect(address, timeout)
            .map_err(|source| LinkError::Connect { address: address.to_string(), source })?;
        let mut inputs = vec![INPUTS.iter().map(|(n, _)| n.to_string()).collect()];
        if tool_outputs {
            inputs.push(TOOL_OUTPUTS.iter().map(|n| n.to_string()).collect());
        }
        let outputs = SAMPLE_FIELDS.iter().copied().chain(OUTPUTS.iter().map(|(n, _)| *n)).map(String::from).collect();
        let socket =
            stream.try_clone().map_err(|source| LinkError::Connect { address: address.to_string(), source })?;
        let mut client = Client::new(stream);
        let connected = client.handshake(&Setup { frequency, outputs, inputs })?;
        Ok(Link { client, socket, connected, tool_outputs })
    }

    /// From now on, a controller silent for `timeout` is gone (once streaming, a few periods).
    pub fn set_timeout(&self, timeout: Duration) -> Result<(), LinkError> {
        self.socket.set_read_timeout(Some(timeout)).map_err(|e| LinkError::Rtde(ClientError::Io(e)))
    }

    /// The newest data package: after a hold-up, the packages queued behind it are passed
    /// over (their moments are gone), so the frame answers the arm as it is now. A timeout
    /// that fired late is read past once (see the module's header).
    pub fn read(&mut self) -> Result<Sample, LinkError> {
        let asked = Instant::now();
        let (values, skipped) = match self.client.read_newest_outputs(&self.connected.output) {
            Err(ClientError::Io(e)) => {
                let timeout = self.socket.read_timeout().ok().flatten();
                let Some((waited, timeout)) = late_timeout(&e, asked.elapsed(), timeout) else {
                    return Err(ClientError::Io(e).into());
                };
                tracing::info!(
                    "no data package for {:.0} ms, {:.0} ms past the timeout: this process was held up (the machine \
                     stalled it), so the controller gets one more timeout",
                    waited.as_secs_f64() * 1e3,
                    (waited - timeout).as_secs_f64() * 1e3
                );
                self.client.read_newest_outputs(&self.connected.output)?
            }
            r => r?,
        };
        if skipped > 0 {
            tracing::debug!("passed over {skipped} queued data packages");
        }
        Sample::from_values(&values)
    }

    /// Writes the register frame, and the tool output that closes the gripper if it drives one.
    pub fn write(&mut self, frame: &Frame, tool_output: Option<(u8, bool)>) -> Result<(), LinkError> {
        self.client.write_inputs(&self.connected.inputs[0], &frame.values())?;
        if let (true, Some((bit, high)), Some(recipe)) = (self.tool_outputs, tool_output, self.connected.inputs.get(1))
        {
            let mask = 1u8 << bit;
            let values = [Value::Uint8(mask), Value::Uint8(if high { mask } else { 0 })];
            self.client.write_inputs(recipe, &values)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Error, ErrorKind};

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn only_a_timeout_that_fired_well_past_its_time_was_this_process_held_up() {
        let timed_out = Error::from(ErrorKind::WouldBlock);
        let t = Some(100 * MS);
        // On time, within a kernel tick or two: the controller was silent.
        assert_eq!(late_timeout(&timed_out, 104 * MS, t), None);
        assert_eq!(late_timeout(&Error::from(ErrorKind::TimedOut), 109 * MS, t), None);
        // 36 ms past it (a virtual machine's host held both CPUs up): this process was held up.
        assert_eq!(late_timeout(&timed_out, 136 * MS, t), Some((136 * MS, 100 * MS)));
        assert_eq!(late_timeout(&Error::from(ErrorKind::TimedOut), 136 * MS, t), Some((136 * MS, 100 * MS)));
        // Other errors are what they are; without a timeout nothing times out.
        assert_eq!(late_timeout(&Error::from(ErrorKind::ConnectionReset), 900 * MS, t), None);
        assert_eq!(late_timeout(&timed_out, 900 * MS, None), None);
    }
}
