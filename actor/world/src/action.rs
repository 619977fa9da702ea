//! The 12 discrete actions of the reference (LS-Imagine on MineDojo), in its order.

use crate::error::WorldError;

pub const NUM_ACTIONS: usize = 12;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Action {
    Noop = 0,
    Attack = 1,
    /// Pitch −10° (look up).
    PitchUp = 2,
    /// Pitch +10° (look down).
    PitchDown = 3,
    /// Yaw −10° (turn left).
    YawLeft = 4,
    /// Yaw +10° (turn right).
    YawRight = 5,
    Forward = 6,
    Back = 7,
    StrafeLeft = 8,
    StrafeRight = 9,
    /// Jump + forward, held for 10 steps (sticky).
    Jump = 10,
    Use = 11,
}

impl Action {
    pub const ALL: [Action; NUM_ACTIONS] = [
        Action::Noop,
        Action::Attack,
        Action::PitchUp,
        Action::PitchDown,
        Action::YawLeft,
        Action::YawRight,
        Action::Forward,
        Action::Back,
        Action::StrafeLeft,
        Action::StrafeRight,
        Action::Jump,
        Action::Use,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Action::Noop => "noop",
            Action::Attack => "attack",
            Action::PitchUp => "pitch_up",
            Action::PitchDown => "pitch_down",
            Action::YawLeft => "yaw_left",
            Action::YawRight => "yaw_right",
            Action::Forward => "forward",
            Action::Back => "back",
            Action::StrafeLeft => "strafe_left",
            Action::StrafeRight => "strafe_right",
            Action::Jump => "jump",
            Action::Use => "use",
        }
    }
}

impl TryFrom<usize> for Action {
    type Error = WorldError;
    fn try_from(a: usize) -> Result<Self, WorldError> {
        Action::ALL.get(a).copied().ok_or(WorldError::InvalidAction { action: a })
    }
}

impl From<Action> for usize {
    fn from(a: Action) -> usize {
        a as usize
    }
}
