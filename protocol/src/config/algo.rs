//! The training scheme, or the reference policy, that a run plays (`learning.algo`).

use serde::{Deserialize, Serialize};

/// The training scheme, or a reference policy that learns nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    Ar,
    Vd,
    Iql,
    NoTransformer,
    NoRnn,
    NoFas,
    /// Formation around the BS's estimate, each UAV its own best port (MODEL.md).
    Heuristic,
    /// The same formation, each passive UAV on the port nearest a fixed received level
    /// (`armarl_sim_world::policy::LEVEL_RULE_DB`).
    HeuristicLevel,
    /// Every UAV holds its initial heading, flies level and takes its own best port.
    Straight,
    /// The planner of [`Planner`](super::Planner) given the truth, all UAVs and ports jointly.
    Oracle,
    /// The same planner, each UAV for itself with the others holding their course.
    OracleIndependent,
}

impl Algo {
    /// Every scheme and reference policy, in [`Self::NAMES`] order.
    pub const ALL: [Algo; 11] = [
        Self::Ar,
        Self::Vd,
        Self::Iql,
        Self::NoTransformer,
        Self::NoRnn,
        Self::NoFas,
        Self::Heuristic,
        Self::HeuristicLevel,
        Self::Straight,
        Self::Oracle,
        Self::OracleIndependent,
    ];

    pub const NAMES: &'static str = "ar | vd | iql | no_transformer | no_rnn | no_fas | heuristic | heuristic_level | straight | oracle | oracle_independent";

    /// Whether the scheme trains networks (the reference policies do not).
    pub fn learns(self) -> bool {
        !matches!(
            self,
            Self::Heuristic
                | Self::HeuristicLevel
                | Self::Straight
                | Self::Oracle
                | Self::OracleIndependent
        )
    }

    /// Whether the world plans every UAV's action from the truth (the oracles).
    pub fn is_oracle(self) -> bool {
        matches!(self, Self::Oracle | Self::OracleIndependent)
    }

    /// The name in the config and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ar => "ar",
            Self::Vd => "vd",
            Self::Iql => "iql",
            Self::NoTransformer => "no_transformer",
            Self::NoRnn => "no_rnn",
            Self::NoFas => "no_fas",
            Self::Heuristic => "heuristic",
            Self::HeuristicLevel => "heuristic_level",
            Self::Straight => "straight",
            Self::Oracle => "oracle",
            Self::OracleIndependent => "oracle_independent",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RunConfig;

    #[test]
    fn the_reference_policies_are_schemes_that_do_not_learn() {
        let c = RunConfig::from_toml_str("[learning]\nalgo = \"oracle_independent\"\n").unwrap();
        assert_eq!(c.learning.algo, Algo::OracleIndependent);
        let names: Vec<&str> = Algo::ALL.iter().map(|a| a.name()).collect();
        assert_eq!(names.join(" | "), Algo::NAMES);
        for a in Algo::ALL {
            let named: Algo = toml::Value::String(a.name().into()).try_into().unwrap();
            assert_eq!(named, a);
            let reference = matches!(
                a,
                Algo::Heuristic
                    | Algo::HeuristicLevel
                    | Algo::Straight
                    | Algo::Oracle
                    | Algo::OracleIndependent
            );
            assert_eq!(a.learns(), !reference, "{a:?}");
            assert_eq!(
                a.is_oracle(),
                matches!(a, Algo::Oracle | Algo::OracleIndependent),
                "{a:?}"
            );
        }
    }
}
