//! Every code a header carries, as an enum.
//!
//! A header field stays a `u32` on the wire (any bit pattern can arrive in shared memory;
//! an enum field could not hold a wrong one safely). A receiver turns it into its enum once,
//! with `TryFrom<u32>`, which refuses a value no variant has and names the field; a sender
//! writes `Enum::code()`. The enums are exhaustive on purpose: a new variant must be handled
//! by every `match` in the workspace before it builds.

/// A code no variant of its enum has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{field} code {code} is not one of {}", known.trim_end_matches(", "))]
pub struct UnknownCode {
    /// The header field ("command", "status", "kind" …).
    pub field: &'static str,
    pub code: u32,
    /// The known values, by name and code ("hello (1), saved (2), ").
    pub known: &'static str,
}

macro_rules! wire_code {
    (
        $(#[$meta:meta])*
        $name:ident, field $field:literal {
            $( $(#[$vmeta:meta])* $variant:ident = $code:literal, $text:literal; )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u32)]
        pub enum $name {
            $( $(#[$vmeta])* $variant = $code, )+
        }

        impl $name {
            /// Every variant, in code order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];

            /// What the wire carries.
            pub fn code(self) -> u32 {
                self as u32
            }

            /// The name a person reads (logs, errors).
            pub fn name(self) -> &'static str {
                match self {
                    $(Self::$variant => $text,)+
                }
            }

            /// A code as a person reads it: its name, or "unknown <field> N".
            pub fn describe(code: u64) -> String {
                match u32::try_from(code).ok().map(Self::try_from) {
                    Some(Ok(v)) => v.name().to_string(),
                    _ => format!("unknown {} {code}", $field),
                }
            }
        }

        impl TryFrom<u32> for $name {
            type Error = UnknownCode;

            fn try_from(code: u32) -> Result<Self, UnknownCode> {
                match code {
                    $($code => Ok(Self::$variant),)+
                    _ => Err(UnknownCode {
                        field: $field,
                        code,
                        known: concat!($($text, " (", $code, "), "),+),
                    }),
                }
            }
        }

        impl From<$name> for u32 {
            fn from(v: $name) -> u32 {
                v.code()
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

wire_code! {
    /// What a status message (role → BS) says.
    StatusWhat, field "status" {
        Hello = 1, "hello";
        /// A checkpoint for the epoch in `epoch` is on disk.
        Saved = 2, "saved";
        /// The hello of a process that is to replace the agent of its index at the next
        /// epoch boundary (`armarl swap`); its `instance` differs from the running one's.
        Join = 3, "join";
        /// A swapped-in agent has loaded the UAV's state of `epoch` and saved itself as
        /// that epoch's checkpoint: it is the agent from now on.
        Active = 4, "active";
    }
}

wire_code! {
    /// The kind of process a hello comes from: the world, or an agent of a kind.
    Kind, field "kind" {
        World = 0, "world";
        Gru = 1, "gru";
        Mlp = 2, "mlp";
        Heuristic = 3, "heuristic";
        /// Holds its heading, flies level, takes its own best port.
        Straight = 4, "straight";
        /// Plays the world's oracle advice (only in a run whose world plans).
        Oracle = 5, "oracle";
        /// The heuristic's formation, each passive UAV on the port nearest a fixed level.
        HeuristicLevel = 6, "heuristic_level";
    }
}

wire_code! {
    /// What a control message (BS → role) says.
    Command, field "command" {
        Accept = 1, "accept";
        Refuse = 2, "refuse";
        /// World: run the episode in `episode`.
        RunEpisode = 3, "run episode";
        /// Save a checkpoint for `epoch` and say [`StatusWhat::Saved`].
        Checkpoint = 4, "checkpoint";
        Stop = 5, "stop";
        /// To a swapped-in agent: take over from epoch `epoch`'s checkpoint and say
        /// [`StatusWhat::Active`].
        Activate = 6, "activate";
    }
}

wire_code! {
    /// Which field of a hello the BS refused.
    Refusal, field "refusal" {
        Version = 1, "protocol version";
        Actions = 2, "action count";
        Chi = 3, "χ size";
        Kind = 4, "agent kind";
        Observation = 5, "observation length";
        /// A replacement for this agent is already waiting (got 1, expected 0).
        Pending = 6, "pending replacements";
        /// The wire precision of a learning agent's tensors and gradients.
        Precision = 7, "wire precision";
    }
}

wire_code! {
    /// How an update's tensors and gradients travel (`wire.precision`): f32 as computed,
    /// bf16 (half the bytes), or int8 with an f32 scale per block of values (about a
    /// quarter). The codec is [`crate::wire::precision`].
    #[derive(serde::Serialize, serde::Deserialize)]
    #[serde(rename_all = "snake_case")]
    Precision, field "precision" {
        F32 = 1, "f32";
        Bf16 = 2, "bf16";
        Int8 = 3, "int8";
    }
}

impl Refusal {
    /// A refused field's value as a person reads it (kinds by name).
    pub fn show(self, v: u64) -> String {
        match self {
            Refusal::Kind => Kind::describe(v),
            Refusal::Precision => Precision::describe(v),
            _ => v.to_string(),
        }
    }
}

/// Why a hello does not fit: the refused field, the value the BS expects and the value
/// sent. Every refusal — the BS's log, the refused role's error, the launcher's answer to
/// `armarl swap` — reads as this type's `Display`, so the wording is written once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Misfit {
    pub what: Refusal,
    pub expected: u64,
    pub got: u64,
}

impl Misfit {
    pub fn new(what: Refusal, expected: u64, got: u64) -> Self {
        Self {
            what,
            expected,
            got,
        }
    }

    /// The value sent is the value expected.
    pub fn fits(&self) -> bool {
        self.expected == self.got
    }

    /// A misfit read from a header's `reason`, `expected` and `got` fields; an unknown
    /// `reason` is refused by name.
    pub fn from_wire(reason: u32, expected: u64, got: u64) -> Result<Self, UnknownCode> {
        Ok(Self::new(Refusal::try_from(reason)?, expected, got))
    }
}

impl std::fmt::Display for Misfit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {} where the BS expects {}",
            self.what,
            self.what.show(self.got),
            self.what.show(self.expected)
        )
    }
}

wire_code! {
    /// What a slot-reports message (world → BS) is.
    ReportsWhat, field "reports" {
        /// The episode begins; `active` holds the BS's starting guess of the target.
        Begin = 1, "begin";
        Slot = 2, "slot";
    }
}

wire_code! {
    /// What a progress message (BS → launcher) says.
    ProgressWhat, field "progress" {
        /// Every hello was accepted; training starts.
        Ready = 1, "ready";
        /// A training episode (and its update) finished.
        Episode = 2, "episode";
        /// An epoch finished; `mean_error` is its evaluation's.
        Epoch = 3, "epoch";
        /// Every epoch is done and written.
        Done = 4, "done";
        /// Agent `agent` was replaced at the end of epoch `epoch` (`armarl swap`).
        Swapped = 5, "swapped";
        /// A swap of agent `agent` was refused: `reason` (a [`Refusal`] code), `expected`,
        /// `got`; the running agent goes on.
        SwapRefused = 6, "swap refused";
    }
}

wire_code! {
    /// How a swap ended (launcher → `armarl swap`).
    SwapOutcome, field "outcome" {
        /// The new agent took over at the end of epoch `epoch`.
        Swapped = 1, "swapped";
        /// The BS refused the new agent (`reason`, `expected`, `got`); nothing changed.
        Refused = 2, "refused";
        /// The new agent could not start or failed before it joined (payload: why).
        Failed = 3, "failed";
        /// The launcher did not take the request (payload: why).
        Rejected = 4, "rejected";
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<E>(all: &[E], field: &str)
    where
        E: Copy
            + PartialEq
            + std::fmt::Debug
            + std::fmt::Display
            + TryFrom<u32, Error = UnknownCode>,
        u32: From<E>,
    {
        for &v in all {
            assert_eq!(E::try_from(u32::from(v)), Ok(v));
            assert!(!v.to_string().is_empty());
        }
        let codes: Vec<u32> = all.iter().map(|&v| u32::from(v)).collect();
        let unknown = (0..=codes.iter().max().unwrap() + 1)
            .find(|c| !codes.contains(c))
            .unwrap();
        for code in [unknown, u32::MAX] {
            let e = E::try_from(code).unwrap_err();
            assert_eq!((e.field, e.code), (field, code));
            let text = e.to_string();
            assert!(text.contains(&format!("{field} code {code}")), "{text}");
            // The message lists every known value by name.
            for &v in all {
                assert!(text.contains(&v.to_string()), "{text} lacks {v}");
            }
        }
    }

    #[test]
    fn every_code_round_trips_and_an_unknown_one_is_refused_by_name() {
        round_trip(StatusWhat::ALL, "status");
        round_trip(Kind::ALL, "kind");
        round_trip(Command::ALL, "command");
        round_trip(Refusal::ALL, "refusal");
        round_trip(ReportsWhat::ALL, "reports");
        round_trip(ProgressWhat::ALL, "progress");
        round_trip(SwapOutcome::ALL, "outcome");
        round_trip(Precision::ALL, "precision");
    }

    #[test]
    fn a_refused_kind_reads_by_name() {
        assert_eq!(Refusal::Kind.show(1), "gru");
        assert_eq!(Refusal::Kind.show(99), "unknown kind 99");
        assert_eq!(Refusal::Chi.show(32), "32");
        assert_eq!(Refusal::Precision.show(2), "bf16");
        assert_eq!(Refusal::Precision.show(9), "unknown precision 9");
    }

    #[test]
    fn a_misfit_names_the_field_the_value_sent_and_the_value_expected() {
        let kind = Misfit::from_wire(Refusal::Kind.code(), 1, 99).unwrap();
        assert_eq!(
            kind.to_string(),
            "agent kind unknown kind 99 where the BS expects gru"
        );
        let actions = Misfit::from_wire(Refusal::Actions.code(), 12, 24).unwrap();
        assert_eq!(
            actions.to_string(),
            "action count 24 where the BS expects 12"
        );
        let err = Misfit::from_wire(77, 1, 2).unwrap_err();
        assert_eq!((err.field, err.code), ("refusal", 77));
    }
}
