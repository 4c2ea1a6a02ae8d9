//! The two presets: the system model's defaults (`default`) and the paper's literal
//! choices (`paper`). A file overrides any subset of one of them.

use super::*;

impl RunConfig {
    /// The system model's defaults.
    pub fn default_preset() -> Self {
        Self {
            preset: Preset::Default,
            geometry: Geometry {
                active_start: [300.0, 300.0, 300.0],
                passive_start: vec![
                    [237.0, 890.0, 744.0],
                    [310.0, 743.0, 891.0],
                    [832.0, 497.0, 328.0],
                    [548.0, 647.0, 400.0],
                ],
                bs: [0.0, 0.0, 20.0],
                target_start: [500.0, 600.0, 500.0],
                init_jitter_m: 0.0,
                box_min: [0.0, 0.0, 20.0],
                box_max: [1500.0, 1500.0, 1200.0],
            },
            motion: Motion {
                slot_s: 1.0,
                episode_slots: 25,
                uav_speed_mps: 5.0,
                heading_changes_deg: vec![-60.0, -30.0, 0.0, 30.0, 60.0],
                climb_angles_deg: vec![-60.0, -30.0, 0.0, 30.0, 60.0],
            },
            target: Target {
                trajectory: Trajectory::CLine,
                speed_mps: 5.0,
                uncertainty: 0.0,
                turn_deg: 90.0,
                c_line_radius_m: 300.0,
                circle_radius_m: 100.0,
                circle_climb_mps: 0.5,
                s_line_amplitude_deg: 60.0,
                s_line_period_s: 10.0,
            },
            sensing: Sensing {
                ranging: Ranging::Crlb,
                active_power_w: 5.0,
                rcs_m2: 0.1,
                noise_dbm: -90.0,
                carrier_hz: 2e9,
                processing_gain: 1e4,
                radar_bandwidth_hz: 20e6,
                prop1_b: 1.0,
            },
            report: ReportLink {
                carrier_hz: 2e9,
                path_loss_exponent: 2.2,
                ref_distance_m: 1.0,
                shadowing_std_db: 4.0,
                shadowing_corr_m: 50.0,
                paths: 5,
                passive_power_w: 5.0,
                noise_dbm: -90.0,
                payload_bits: 1000.0,
                bandwidth_hz: 1e6,
                deadline_s: 0.03,
            },
            fas: Fas {
                ports: 32,
                size_wavelengths: 5.0,
                csi: Csi::Ports,
            },
            constraints: Constraints {
                l_min_m: 20.0,
                l_max_m: 1000.0,
            },
            // Chosen so that a movement shows in the reward (issue #9's note has the
            // measurements: bs-coordinator/tests/reward_signal.rs): the error in units of
            // 10 m, half the old miss penalty (a miss already raises the error; at 0.1 the
            // ports collapse), and the geometry's predicted MSE in units of 10 m², which
            // no fading blurs. The paper
            // preset restores the paper's reward.
            reward: Reward {
                penalty_mode: PenaltyMode::Add,
                xi_scale_m: 10.0,
                penalty: 0.5,
                xi_clip_m: 30.0,
                shaping: Shaping::Geometry,
                shaping_scale_m2: 10.0,
            },
            estimator: Estimator {
                // On the same recorded report streams the tracker has 1/4 of the least
                // squares' MSE (bs-coordinator/tests/tracker.rs); the paper preset keeps ls.
                method: EstimatorMethod::Tracker,
                max_iterations: 20,
                tolerance_m: 1e-6,
                process_noise_mps2: 1.0,
                gate_sigma: 4.0,
                reset_trace_m2: 1e4,
                reset_gated_slots: 2,
                fix_gate_sigma: 0.0,
                // Tuned on the training episodes of seeds 1 and 2 at the nine points of
                // Fig. 7 (docs/results.md, "Targets that turn").
                imm: Imm {
                    transition: vec![vec![0.85, 0.15], vec![0.15, 0.85]],
                    start: vec![0.5, 0.5],
                    cv_noise_mps2: 0.1,
                    ct_noise_mps2: 2.5,
                    turn_noise_dps2: 100.0,
                    turn_rate_start_dps: 10.0,
                },
            },
            planner: Planner {
                horizon_slots: 5,
                sweeps: 3,
                samples: 32,
            },
            learning: Learning {
                algo: Algo::Ar,
                q_head: QHead::Factorised,
                shared_port_scorer: true,
                // Issue #9's note: with every UAV on its strongest port 3.9 % of reports
                // drown in the others' interference; a UAV that can learn a level gives up
                // power it does not need.
                port_level: true,
                // The level of the fixed-level rule that reaches the oracle's misses in
                // `examples/coordination_gap.rs` on tuning seed 1 (−105 and −110 dB do).
                port_level_start_db: -110.0,
                port_level_start_weight: 1.0,
                // A trajectory toward the target needs to know where it is (issue #9's
                // note); the paper preset keeps the paper's state.
                observe_estimate: true,
                movement: MovementMode::Learned,
                hidden: 32,
                coordinator_heads: 4,
                coordinator_dim: 32,
                history_slots: 8,
                mixer_embed: 16,
                delta: 0.5,
                // A movement pays off over several slots (issue #9's note).
                gamma: 0.9,
                batch_episodes: 32,
                buffer_episodes: 5000,
                lr: 3e-3,
                grad_clip: 10.0,
                target_sync_updates: 20,
                eps_start: 1.0,
                eps_end: 0.05,
                // 600 of the 1200 training episodes.
                eps_anneal_steps: 15_000,
                update_every: 1,
                split: Split::Exact,
            },
            epochs: Epochs {
                count: 60,
                train_episodes: 20,
                eval_episodes: 10,
                final_episodes: 100,
            },
            cluster: Cluster {
                hello_timeout_s: 60.0,
                peer_timeout_s: 60.0,
                restart: Restarts {
                    bs: RestartPolicy::ON_FAILURE,
                    world: RestartPolicy::ON_FAILURE,
                    agents: RestartPolicy::ON_FAILURE,
                },
            },
            seeds: Seeds {
                seed: 1,
                eval_seed: 1_000_003,
            },
            wire: Wire {
                precision: Precision::F32,
            },
        }
    }

    /// The paper's literal choices where the system model departs: ranging `σ² = 1/γ` with
    /// no processing gain, AoD-only state without the BS's estimate, shadowing drawn afresh
    /// every slot, a joint Q head (one output per port), the replace-mode penalty of 1e6 with
    /// `ξ_scale = 1`, no error clip and no geometry term in the reward; and the system model's learner values (hidden 64, γ 0.99, lr 5e-4,
    /// target sync every 200 updates, ε over 50 000 steps, 200 epochs).
    pub fn paper_preset() -> Self {
        let mut c = Self::default_preset();
        c.preset = Preset::Paper;
        let l = &mut c.learning;
        l.shared_port_scorer = false;
        l.port_level = false;
        l.observe_estimate = false;
        l.hidden = 64;
        l.coordinator_dim = 64;
        l.mixer_embed = 32;
        l.gamma = 0.99;
        l.lr = 5e-4;
        l.target_sync_updates = 200;
        l.eps_anneal_steps = 50_000;
        c.epochs.count = 200;
        c.reward.xi_clip_m = 0.0;
        c.reward.shaping = Shaping::None;
        c.sensing.ranging = Ranging::Paper;
        c.sensing.processing_gain = 1.0;
        c.report.shadowing_corr_m = 0.0;
        c.fas.csi = Csi::Aod;
        c.learning.q_head = QHead::Joint;
        c.reward.penalty_mode = PenaltyMode::Replace;
        c.reward.penalty = 1e6;
        c.reward.xi_scale_m = 1.0;
        c.estimator.method = EstimatorMethod::Ls;
        c
    }

    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::Default => Self::default_preset(),
            Preset::Paper => Self::paper_preset(),
        }
    }
}
