//! The shared reward `R_t` from the positioning error and the slot's violations.

use armarl_protocol::config::{PenaltyMode, Reward};

/// `R_t` for positioning error `xi_m` (m) and `violations` constraint violations:
/// `add`: `−ξ/ξ_scale − penalty·violations`; `replace`: `−ξ/ξ_scale` without violation,
/// else `−penalty`; with `xi_clip_m > 0`, ξ is first capped at it.
pub fn reward(cfg: &Reward, xi_m: f64, violations: u32) -> f64 {
    let xi = if cfg.xi_clip_m > 0.0 {
        xi_m.min(cfg.xi_clip_m)
    } else {
        xi_m
    };
    let error_term = -xi / cfg.xi_scale_m;
    match cfg.penalty_mode {
        PenaltyMode::Add => error_term - cfg.penalty * f64::from(violations),
        PenaltyMode::Replace if violations == 0 => error_term,
        PenaltyMode::Replace => -cfg.penalty,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armarl_protocol::RunConfig;

    /// Add mode with ξ scale 10 m, penalty 10 and no clip.
    fn add_mode() -> armarl_protocol::config::Reward {
        let mut r = RunConfig::default_preset().reward;
        r.penalty_mode = armarl_protocol::config::PenaltyMode::Add;
        r.xi_scale_m = 10.0;
        r.penalty = 10.0;
        r.xi_clip_m = 0.0;
        r
    }

    #[test]
    fn add_mode_keeps_the_error_term() {
        let r = add_mode();
        assert_eq!(reward(&r, 25.0, 0), -2.5);
        assert_eq!(reward(&r, 25.0, 2), -2.5 - 20.0);
    }

    #[test]
    fn clipping_caps_the_error_term() {
        let mut r = add_mode();
        r.xi_clip_m = 50.0;
        assert_eq!(reward(&r, 25.0, 0), -2.5);
        assert_eq!(reward(&r, 400.0, 1), -5.0 - 10.0);
    }

    #[test]
    fn replace_mode_is_the_papers() {
        let r = RunConfig::paper_preset().reward;
        assert_eq!(reward(&r, 25.0, 0), -25.0);
        assert_eq!(reward(&r, 25.0, 1), -1e6);
        assert_eq!(reward(&r, 25.0, 3), -1e6);
    }
}
