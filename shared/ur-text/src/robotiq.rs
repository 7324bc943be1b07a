//! The Robotiq 2F-85 socket (`../shared/notes/ur5-rtde.md`): `SET ACT 1`,
//! `SET POS 255 SPE 255 FOR 100 GTO 1` (answered `ack`), `GET POS` (answered `POS 227`),
//! `GET OBJ` (0 moving, 1 or 2 object detected, 3 at the requested position). Position 0 is
//! fully open (85 mm), 255 fully closed.

use crate::MAX_LINE;

/// The gripper's variables.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Var {
    /// Activation.
    Act,
    /// Go to the requested position.
    Gto,
    /// Position request / position.
    Pos,
    Spe,
    For,
    /// Object detection status.
    Obj,
    /// Gripper status (3: activated).
    Sta,
    /// The position echo of the last request.
    Pre,
}

impl Var {
    pub const ALL: [Var; 8] = [Var::Act, Var::Gto, Var::Pos, Var::Spe, Var::For, Var::Obj, Var::Sta, Var::Pre];

    pub fn word(self) -> &'static str {
        match self {
            Var::Act => "ACT",
            Var::Gto => "GTO",
            Var::Pos => "POS",
            Var::Spe => "SPE",
            Var::For => "FOR",
            Var::Obj => "OBJ",
            Var::Sta => "STA",
            Var::Pre => "PRE",
        }
    }

    fn parse(word: &str) -> Option<Var> {
        Var::ALL.into_iter().find(|v| v.word() == word)
    }

    /// Whether a client may set it.
    fn settable(self) -> bool {
        matches!(self, Var::Act | Var::Gto | Var::Pos | Var::Spe | Var::For)
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Request {
    Set(Vec<(Var, u8)>),
    Get(Var),
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RobotiqError {
    #[error("a line of {0} bytes is longer than {MAX_LINE}")]
    TooLong(usize),
    #[error("`{0}` is neither SET nor GET")]
    Verb(String),
    #[error("`{0}` is not a gripper variable")]
    Var(String),
    #[error("{0} cannot be set")]
    ReadOnly(&'static str),
    #[error("`{value}` for {var} is not a number in 0..=255")]
    Value { var: &'static str, value: String },
    #[error("SET needs variable and value pairs")]
    Pairs,
    #[error("GET takes one variable")]
    GetOne,
    #[error("the answer `{0}` is neither `ack` nor `<VAR> <value>`")]
    Answer(String),
}

impl Request {
    pub fn parse(line: &str) -> Result<Request, RobotiqError> {
        if line.len() > MAX_LINE {
            return Err(RobotiqError::TooLong(line.len()));
        }
        let mut words = line.split_whitespace();
        let verb = words.next().unwrap_or("");
        let rest: Vec<&str> = words.collect();
        let var = |w: &str| Var::parse(w).ok_or_else(|| RobotiqError::Var(w.to_string()));
        match verb {
            "SET" => {
                if rest.is_empty() || !rest.len().is_multiple_of(2) {
                    return Err(RobotiqError::Pairs);
                }
                let mut pairs = Vec::new();
                for pair in rest.chunks(2) {
                    let v = var(pair[0])?;
                    if !v.settable() {
                        return Err(RobotiqError::ReadOnly(v.word()));
                    }
                    let value = pair[1]
                        .parse::<u8>()
                        .map_err(|_| RobotiqError::Value { var: v.word(), value: pair[1].to_string() })?;
                    pairs.push((v, value));
                }
                Ok(Request::Set(pairs))
            }
            "GET" => match rest.as_slice() {
                [w] => Ok(Request::Get(var(w)?)),
                _ => Err(RobotiqError::GetOne),
            },
            other => Err(RobotiqError::Verb(other.to_string())),
        }
    }

    pub fn line(&self) -> String {
        match self {
            Request::Set(pairs) => {
                let body: Vec<String> = pairs.iter().map(|(v, x)| format!("{} {x}", v.word())).collect();
                format!("SET {}\n", body.join(" "))
            }
            Request::Get(v) => format!("GET {}\n", v.word()),
        }
    }
}

/// An answer: `ack` to a SET, `<VAR> <value>` to a GET.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Answer {
    Ack,
    Value(Var, u8),
}

impl Answer {
    pub fn line(&self) -> String {
        match self {
            Answer::Ack => "ack\n".into(),
            Answer::Value(v, x) => format!("{} {x}\n", v.word()),
        }
    }

    pub fn parse(line: &str) -> Result<Answer, RobotiqError> {
        let bad = || RobotiqError::Answer(line.chars().take(64).collect());
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["ack"] => Ok(Answer::Ack),
            [w, x] => Ok(Answer::Value(Var::parse(w).ok_or_else(bad)?, x.parse().map_err(|_| bad())?)),
            _ => Err(bad()),
        }
    }
}

/// The finger opening (m) of a 2F-85 at position `pos` (0 open, 255 closed).
pub fn width_of(pos: u8) -> f64 {
    STROKE_M * (1.0 - f64::from(pos) / 255.0)
}

/// The position that opens the fingers to `width` (m), clamped to the stroke.
pub fn pos_of(width: f64) -> u8 {
    (255.0 * (1.0 - (width / STROKE_M).clamp(0.0, 1.0))).round() as u8
}

/// The 2F-85's stroke (m).
pub const STROKE_M: f64 = 0.085;
