//! A Robotiq 2F-85 as the controller's Robotiq socket (TCP 63352) presents it, emulated so
//! that `ur-bridge`'s gripper code runs against something that moves and senses: `SET ACT 1`
//! activates it (`STA` 1 while activating, 3 once activated), and with `GTO 1` the fingers
//! travel towards the requested position `POS` at the speed `SPE` asks (0..255 mapped onto the
//! 2F-85's 20..150 mm/s), in the controller's clock. `OBJ` is 0 while moving, 3 at the
//! requested position, 2 when closing stalled on an object. An object is optional: with a
//! width given, fingers closing past that width stall at it; without one they always arrive.
//! The object can change ([`Gripper::set_object`]): `crate::workcell` puts the primitive
//! between the fingers there as they start to close.
//!
//! Emulation choices where the real gripper's details do not matter to the cell: activation
//! takes [`ACTIVATION_S`] and moves no finger; force (`FOR`) is kept and echoed but changes
//! nothing; the fingers reach exactly 0 and 255 (a real one calibrates a little short); an
//! object only stops fingers closing onto it from wider than it (`OBJ` 1, stopped while
//! opening, never occurs). A line that is not a request is answered `ERR <why>`, and the
//! connection stays open.

use copycell_ur_text::MAX_LINE;
use copycell_ur_text::robotiq::{Answer, Request, STROKE_M, Var};

use crate::lines::Line;

/// How long activation takes (controller seconds).
pub const ACTIVATION_S: f64 = 0.5;
/// The 2F-85's slowest and fastest finger speed (m/s), at `SPE` 0 and 255.
pub const MIN_SPEED_M_S: f64 = 0.020;
pub const MAX_SPEED_M_S: f64 = 0.150;

/// `STA`: reset, activating, activated.
pub mod status {
    pub const RESET: u8 = 0;
    pub const ACTIVATING: u8 = 1;
    pub const ACTIVATED: u8 = 3;
}

/// `OBJ`: moving, stalled while opening, stalled while closing, at the requested position.
pub mod object {
    pub const MOVING: u8 = 0;
    pub const STALLED_OPENING: u8 = 1;
    pub const STALLED_CLOSING: u8 = 2;
    pub const AT_POSITION: u8 = 3;
}

/// Why a gripper cannot be emulated as asked.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GripperError {
    #[error("an object {0} m wide does not fit between the 2F-85's fingers (0..={STROKE_M} m)")]
    ObjectWidth(f64),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Gripper {
    act: u8,
    gto: u8,
    /// The requested position (`PRE` echoes it).
    pre: u8,
    spe: u8,
    force: u8,
    sta: u8,
    obj: u8,
    /// Controller seconds of activation left.
    activating: f64,
    /// The fingers' position, in position units (0 open … 255 closed), fractional.
    position: f64,
    /// The position at which closing fingers meet the object, if there is one.
    object_at: Option<f64>,
}

/// The position (fractional) of a finger opening `width` (m).
fn position_of(width: f64) -> f64 {
    255.0 * (1.0 - (width / STROKE_M).clamp(0.0, 1.0))
}

impl Gripper {
    /// A gripper not yet activated, fully open; with `object_width` (m) an object between
    /// its fingers, which stalls them when closing.
    pub fn new(object_width: Option<f64>) -> Result<Gripper, GripperError> {
        let object_at = match object_width {
            Some(w) if w.is_finite() && (0.0..=STROKE_M).contains(&w) => Some(position_of(w)),
            Some(w) => return Err(GripperError::ObjectWidth(w)),
            None => None,
        };
        Ok(Gripper {
            act: 0,
            gto: 0,
            pre: 0,
            spe: 0,
            force: 0,
            sta: status::RESET,
            obj: object::MOVING,
            activating: 0.0,
            position: 0.0,
            object_at,
        })
    }

    /// Puts an object `width_m` wide between the fingers, or none: closing fingers stall on it.
    pub fn set_object(&mut self, width_m: Option<f64>) -> Result<(), GripperError> {
        self.object_at = match width_m {
            Some(w) if w.is_finite() && (0.0..=STROKE_M).contains(&w) => Some(position_of(w)),
            Some(w) => return Err(GripperError::ObjectWidth(w)),
            None => None,
        };
        Ok(())
    }

    /// The object between stalled fingers is gone (it was not where they closed): they close on.
    pub fn slip(&mut self) {
        self.object_at = None;
        if self.obj == object::STALLED_CLOSING {
            self.obj = object::MOVING;
        }
    }

    /// Whether the fingers are moving towards a more closed position.
    pub fn closing(&self) -> bool {
        self.moving() && f64::from(self.pre) > self.position
    }

    /// Whether the fingers are moving towards a more open position.
    pub fn opening(&self) -> bool {
        self.moving() && f64::from(self.pre) < self.position
    }

    /// Whether closing fingers stalled on the object.
    pub fn stalled_on_object(&self) -> bool {
        self.obj == object::STALLED_CLOSING
    }

    fn moving(&self) -> bool {
        self.sta == status::ACTIVATED && self.gto == 1 && self.obj == object::MOVING
    }

    /// The answer line (newline included) to one request line.
    pub fn answer_line(&mut self, line: &str) -> String {
        match Request::parse(line) {
            Ok(request) => self.answer(&request).line(),
            Err(e) => format!("ERR {e}\n"),
        }
    }

    /// The answer line to one line off the socket (one too long is an error too).
    pub fn answer_to(&mut self, line: &Line) -> String {
        match line {
            Line::Text(text) => self.answer_line(text),
            Line::TooLong(n) => format!("ERR a line of {n} bytes is longer than {MAX_LINE}\n"),
        }
    }

    /// The answer to one request, applied.
    pub fn answer(&mut self, request: &Request) -> Answer {
        match request {
            Request::Set(pairs) => {
                self.set(pairs);
                Answer::Ack
            }
            Request::Get(var) => Answer::Value(*var, self.get(*var)),
        }
    }

    fn get(&self, var: Var) -> u8 {
        match var {
            Var::Act => self.act,
            Var::Gto => self.gto,
            Var::Pos => self.position.round().clamp(0.0, 255.0) as u8,
            Var::Spe => self.spe,
            Var::For => self.force,
            Var::Obj => self.obj,
            Var::Sta => self.sta,
            Var::Pre => self.pre,
        }
    }

    fn set(&mut self, pairs: &[(Var, u8)]) {
        let was_active = self.act == 1;
        let mut motion = false;
        for (var, value) in pairs {
            match var {
                Var::Act => self.act = u8::from(*value != 0),
                Var::Gto => self.gto = u8::from(*value != 0),
                Var::Pos => self.pre = *value,
                Var::Spe => self.spe = *value,
                Var::For => self.force = *value,
                // The codec refuses to set the read-only ones.
                Var::Obj | Var::Sta | Var::Pre => {}
            }
            motion |= matches!(var, Var::Gto | Var::Pos | Var::Spe | Var::For);
        }
        match (was_active, self.act == 1) {
            (_, false) => {
                // Reset: the fingers stop where they are.
                self.sta = status::RESET;
                self.gto = 0;
                self.obj = object::MOVING;
            }
            (false, true) => {
                self.sta = status::ACTIVATING;
                self.activating = ACTIVATION_S;
                self.obj = object::MOVING;
            }
            (true, true) => {}
        }
        // A new motion request: moving until the next tick says otherwise, so that a client
        // reading OBJ right after its SET never sees the previous motion's result.
        if motion && self.gto == 1 && self.sta == status::ACTIVATED {
            self.obj = object::MOVING;
        }
    }

    /// The finger speed `SPE` asks for (m/s).
    pub fn speed_m_s(spe: u8) -> f64 {
        MIN_SPEED_M_S + (MAX_SPEED_M_S - MIN_SPEED_M_S) * f64::from(spe) / 255.0
    }

    /// The finger opening now (m).
    pub fn width(&self) -> f64 {
        STROKE_M * (1.0 - self.position / 255.0)
    }

    /// `dt` controller seconds on.
    pub fn tick(&mut self, dt: f64) {
        if self.sta == status::ACTIVATING {
            self.activating -= dt;
            if self.activating <= 0.0 {
                self.sta = status::ACTIVATED;
            }
            return;
        }
        if self.sta != status::ACTIVATED || self.gto == 0 || self.obj != object::MOVING {
            return;
        }
        let target = f64::from(self.pre);
        let step = Gripper::speed_m_s(self.spe) / STROKE_M * 255.0 * dt;
        let closing = target > self.position;
        let next = if closing { (self.position + step).min(target) } else { (self.position - step).max(target) };
        match self.object_at {
            // Closing onto the object: the fingers stall on it.
            Some(at) if closing && self.position <= at && next >= at && target > at => {
                self.position = at;
                self.obj = object::STALLED_CLOSING;
            }
            _ => {
                self.position = next;
                if next == target {
                    self.obj = object::AT_POSITION;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

    use super::*;
    use copycell_ur_text::robotiq::{pos_of, width_of};

    const DT: f64 = 0.002;

    fn run(g: &mut Gripper, seconds: f64) {
        for _ in 0..(seconds / DT).round() as usize {
            g.tick(DT);
        }
    }

    fn activated(object: Option<f64>) -> Gripper {
        let mut g = Gripper::new(object).unwrap();
        assert_eq!(g.answer_line("SET ACT 1"), "ack\n");
        assert_eq!(g.answer_line("GET STA"), "STA 1\n");
        run(&mut g, ACTIVATION_S + 0.01);
        assert_eq!(g.answer_line("GET STA"), "STA 3\n");
        g
    }

    /// Ticks until OBJ leaves 0; the controller seconds it took.
    fn until_done(g: &mut Gripper) -> f64 {
        let mut t = 0.0;
        while g.get(Var::Obj) == object::MOVING {
            g.tick(DT);
            t += DT;
            assert!(t < 10.0, "the fingers never stopped");
        }
        t
    }

    #[test]
    fn closes_and_opens_fully_at_the_speed_spe_asks() {
        let mut g = activated(None);
        assert_eq!(g.answer_line("SET POS 255 SPE 255 FOR 100 GTO 1"), "ack\n");
        assert_eq!(g.answer_line("GET OBJ"), "OBJ 0\n", "moving at once");
        let t = until_done(&mut g);
        // 85 mm at 150 mm/s.
        assert!((t - STROKE_M / MAX_SPEED_M_S).abs() < 0.01, "closed in {t} s");
        assert_eq!(g.answer_line("GET OBJ"), "OBJ 3\n");
        assert_eq!(g.answer_line("GET POS"), "POS 255\n");
        assert_eq!(g.answer_line("GET PRE"), "PRE 255\n");
        assert_eq!(g.answer_line("GET FOR"), "FOR 100\n");
        // Opening at SPE 0: 20 mm/s.
        assert_eq!(g.answer_line("SET POS 0 SPE 0 GTO 1"), "ack\n");
        run(&mut g, 1.0);
        assert_eq!(g.get(Var::Obj), object::MOVING);
        assert!((g.width() - 0.020).abs() < 1e-3, "20 mm open after 1 s: {}", g.width());
        let t = until_done(&mut g) + 1.0;
        assert!((t - STROKE_M / MIN_SPEED_M_S).abs() < 0.01, "opened in {t} s");
        assert_eq!((g.get(Var::Pos), g.get(Var::Obj)), (0, object::AT_POSITION));
    }

    #[test]
    fn an_object_stalls_closing_fingers_at_its_width() {
        let mut g = activated(Some(0.04));
        g.answer_line("SET POS 255 SPE 128 FOR 50 GTO 1");
        until_done(&mut g);
        assert_eq!(g.answer_line("GET OBJ"), "OBJ 2\n");
        assert!((g.width() - 0.04).abs() < 1e-12);
        assert_eq!(g.get(Var::Pos), pos_of(0.04));
        // Opening leaves the object: the fingers reach the position asked.
        g.answer_line("SET POS 10 GTO 1");
        assert!(until_done(&mut g) > 0.0);
        assert_eq!((g.get(Var::Pos), g.get(Var::Obj)), (10, object::AT_POSITION));
        // Closing to a width wider than the object never touches it.
        g.answer_line(&format!("SET POS {} GTO 1", pos_of(0.06)));
        until_done(&mut g);
        assert_eq!(g.get(Var::Obj), object::AT_POSITION);
        assert!((g.width() - width_of(pos_of(0.06))).abs() < 1e-12);
    }

    #[test]
    fn nothing_moves_before_activation_nor_without_gto_and_reset_stops_it() {
        let mut g = Gripper::new(None).unwrap();
        g.answer_line("SET POS 255 SPE 255 GTO 1");
        run(&mut g, 1.0);
        assert_eq!((g.get(Var::Pos), g.get(Var::Sta)), (0, status::RESET));
        let mut g = activated(None);
        g.answer_line("SET POS 255 SPE 255");
        run(&mut g, 1.0);
        assert_eq!(g.get(Var::Pos), 0, "no GTO, no motion");
        g.answer_line("SET GTO 1");
        run(&mut g, 0.2);
        let part = g.get(Var::Pos);
        assert!(part > 0 && part < 255);
        g.answer_line("SET ACT 0");
        run(&mut g, 1.0);
        assert_eq!((g.get(Var::Pos), g.get(Var::Sta), g.get(Var::Gto)), (part, status::RESET, 0));
    }

    #[test]
    fn bad_lines_get_an_error_line_and_change_nothing() {
        let mut g = activated(None);
        let before = g.clone();
        for line in ["FOO", "SET POS", "SET OBJ 1", "SET POS 256", "GET", "GET XYZ", ""] {
            let answer = g.answer_line(line);
            assert!(answer.starts_with("ERR ") && answer.ends_with('\n'), "{line:?}: {answer:?}");
        }
        assert!(g.answer_to(&Line::TooLong(300)).starts_with("ERR "));
        assert_eq!(g, before);
        assert_eq!(Gripper::new(Some(0.1)), Err(GripperError::ObjectWidth(0.1)));
        assert!(Gripper::new(Some(f64::NAN)).is_err());
    }

    #[test]
    fn an_object_put_between_the_fingers_stalls_them_and_they_say_which_way_they_move() {
        let mut g = activated(None);
        assert!(g.set_object(Some(0.2)).is_err());
        for (object, asked) in [(Some(0.040), 0.035), (None, 0.035), (Some(0.060), 0.055)] {
            g.answer(&Request::Set(vec![(Var::Pos, pos_of(asked)), (Var::Spe, 255), (Var::Gto, 1)]));
            assert!(g.closing() && !g.opening());
            g.set_object(object).unwrap();
            until_done(&mut g);
            assert_eq!(g.stalled_on_object(), object.is_some());
            let want = object.unwrap_or(width_of(pos_of(asked)));
            assert!((g.width() - want).abs() < 1e-9, "{} against {want}", g.width());
            g.answer(&Request::Set(vec![(Var::Pos, 0), (Var::Gto, 1)]));
            assert!(g.opening() && !g.closing() && !g.stalled_on_object());
            g.set_object(None).unwrap();
            until_done(&mut g);
            assert_eq!((g.get(Var::Obj), g.get(Var::Pos)), (object::AT_POSITION, 0));
        }
    }
}
