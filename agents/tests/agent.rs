//! The agent's acting, memory and update halves as a user of the crate sees them.

use armarl_agents::network::Head;
use armarl_agents::{Agent, AgentConfig, AgentError};
use armarl_protocol::RunConfig;
use armarl_protocol::config::{Algo, QHead};
use armarl_protocol::ids::EpisodeId;

fn obs(n: usize, s: usize) -> Vec<f32> {
    (0..n).map(|i| ((i + 3 * s) as f32 * 0.41).sin()).collect()
}

fn play(agent: &mut Agent<f32>, id: EpisodeId, explore: bool) -> Vec<u64> {
    agent.begin_episode(id, explore);
    let actions = (0..agent.config.slots)
        .map(|s| agent.act(&obs(agent.config.obs_dim, s)).unwrap())
        .collect();
    agent.end_episode().unwrap();
    actions
}

#[test]
fn heads_follow_the_config() {
    let mut c = RunConfig::default_preset();
    assert_eq!(
        AgentConfig::from_run(&c, 0).head,
        Head::Joint { actions: 25 }
    );
    assert_eq!(
        AgentConfig::from_run(&c, 1).head,
        Head::Factorised {
            movements: 25,
            ports: 32
        }
    );
    c.learning.q_head = QHead::Joint;
    assert_eq!(
        AgentConfig::from_run(&c, 1).head,
        Head::Joint { actions: 800 }
    );
    c.learning.algo = Algo::NoFas;
    let nf = AgentConfig::from_run(&c, 2);
    assert_eq!(nf.head, Head::Joint { actions: 25 });
    assert_eq!(nf.random_ports, Some(32));
}

#[test]
fn factorised_head_scores_movement_plus_port() {
    let h = Head::Factorised {
        movements: 3,
        ports: 2,
    };
    let out = [1.0f64, 5.0, 2.0, 0.5, -1.0];
    // a = m·2 + n: a = 3 is m = 1, n = 1 → 5 + (−1).
    assert_eq!(h.value(&out, 3), 4.0);
    assert_eq!(h.greedy(&out), 2, "best movement 1 with best port 0");
    assert_eq!(h.rows(5), (2, Some(4)));
}

#[test]
fn greedy_acting_is_repeatable_and_exploration_follows_epsilon() {
    let c = RunConfig::default_preset();
    let mut a = Agent::<f32>::new(AgentConfig::from_run(&c, 1));
    let mut b = Agent::<f32>::new(AgentConfig::from_run(&c, 1));
    assert_eq!(
        play(&mut a, EpisodeId::eval(0), false),
        play(&mut b, EpisodeId::eval(0), false)
    );
    assert_eq!(a.steps, 0, "evaluation does not advance ε");
    assert!(a.memory.is_empty(), "evaluation episodes are not stored");
    // ε = 1 at the start: training actions spread over the whole set.
    let acts = play(&mut a, EpisodeId::train(0), true);
    assert_eq!(a.steps, 25);
    assert_eq!(a.memory.len(), 1);
    let distinct: std::collections::HashSet<_> = acts.iter().collect();
    assert!(distinct.len() > 15, "{distinct:?}");
    assert!(acts.iter().all(|&x| x < 800));
    let cfg = &a.config;
    assert!((cfg.epsilon(0) - 1.0).abs() < 1e-12);
    assert!((cfg.epsilon(cfg.eps_anneal_steps / 2) - 0.525).abs() < 1e-12);
    assert_eq!(cfg.epsilon(10_000_000), 0.05);
}

#[test]
fn bad_inputs_are_refused_with_the_reason() {
    let c = RunConfig::default_preset();
    let mut a = Agent::<f32>::new(AgentConfig::from_run(&c, 2));
    let (n, h) = (a.config.obs_dim, c.learning.hidden);
    assert_eq!(a.act(&obs(n, 0)), Err(AgentError::NoEpisode { agent: 2 }));
    a.begin_episode(EpisodeId::train(0), true);
    assert_eq!(
        a.act(&obs(n - 1, 0)),
        Err(AgentError::ObservationLength {
            agent: 2,
            got: n - 1,
            expected: n
        })
    );
    let mut bad = obs(n, 0);
    bad[4] = f32::NAN;
    assert!(matches!(
        a.act(&bad),
        Err(AgentError::ObservationNotFinite { index: 4, .. })
    ));
    a.act(&obs(n, 0)).unwrap();
    assert!(matches!(
        a.end_episode(),
        Err(AgentError::EpisodeLength {
            got: 1,
            expected: 25,
            ..
        })
    ));
    assert!(matches!(
        a.update_forward(&[EpisodeId::train(9)]),
        Err(AgentError::UnknownEpisode { .. })
    ));
    assert_eq!(
        a.backward(&[], &[]),
        Err(AgentError::NoPendingUpdate { agent: 2 })
    );
    play(&mut a, EpisodeId::train(1), true);
    let t = a.update_forward(&[EpisodeId::train(1)]).unwrap();
    assert_eq!((t.q_taken.len(), t.chi.len()), (25, 25 * h));
    let err = a.backward(&[0.0; 3], &vec![0.0; 25 * h]).unwrap_err();
    assert!(
        err.to_string().contains("dL/dQ has 3 values, expected 25"),
        "{err}"
    );
    let mut nan = vec![0.0; 25];
    nan[7] = f32::INFINITY;
    assert!(matches!(
        a.backward(&nan, &vec![0.0; 25 * h]),
        Err(AgentError::GradientNotFinite { index: 7, .. })
    ));
    // After refusals the update can still be completed with valid gradients.
    a.update_backward(&[1e-3; 25], &vec![0.0; 25 * h]).unwrap();
}

#[test]
fn an_update_moves_q_against_the_gradient() {
    // ∂L/∂Q > 0 on every taken action: one step lowers those Q values.
    let c = RunConfig::default_preset();
    let mut a = Agent::<f32>::new(AgentConfig::from_run(&c, 1));
    let h = c.learning.hidden;
    play(&mut a, EpisodeId::train(0), true);
    let ids = [EpisodeId::train(0)];
    let before = a.update_forward(&ids).unwrap();
    a.update_backward(&[1.0; 25], &vec![0.0; 25 * h]).unwrap();
    let after = a.update_forward(&ids).unwrap();
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    assert!(mean(&after.q_taken) < mean(&before.q_taken));
    // The target network does not move until it is synced.
    assert_ne!(a.target.fc1.weight.value, a.online.fc1.weight.value);
    a.sync_target();
    assert_eq!(a.target.fc1.weight.value, a.online.fc1.weight.value);
}

#[test]
fn a_frozen_movement_learner_flies_straight_and_level_and_learns_its_ports() {
    use armarl_protocol::config::MovementMode;
    use armarl_sim_world::motion::ActionSpace;
    let mut c = RunConfig::default_preset();
    c.learning.movement = MovementMode::Straight;
    let space = ActionSpace::new(&c.motion, c.fas.ports);
    let level = space.closest_to_level();
    for k in 0..5 {
        let cfg = AgentConfig::from_run(&c, k);
        let expected = if k == 0 {
            Head::Joint { actions: 1 }
        } else {
            Head::Factorised {
                movements: 1,
                ports: 32,
            }
        };
        assert_eq!(cfg.head, expected, "agent {k}");
        let mut agent = Agent::<f32>::new(cfg);
        // Exploring (ε = 1 at the start) and greedy, every action is straight and level.
        let mut ports = std::collections::BTreeSet::new();
        for (e, explore) in [(0, true), (1, true), (2, false)] {
            for a in play(&mut agent, EpisodeId::train(e), explore) {
                let d = space.decode(k, a).unwrap();
                assert_eq!((d.heading_change, d.climb), level, "agent {k}, action {a}");
                ports.insert(d.port);
            }
        }
        // A passive agent still chooses among its ports.
        assert_eq!(ports.len() > 1, k > 0, "agent {k}: ports {ports:?}");
    }
}

/// With the acting split an agent keeps, as it acts a training episode, exactly what the
/// update's forward pass gives that episode while the networks have not changed: the BS's
/// gradients on either are the same. Greedy evaluation episodes keep nothing.
#[test]
fn the_values_kept_while_acting_are_the_update_forward_pass_of_the_same_networks() {
    for algo in [Algo::Ar, Algo::NoRnn] {
        let mut c = RunConfig::default_preset();
        c.learning.split = armarl_protocol::config::Split::Acting;
        c.learning.algo = algo;
        for index in [0, 3] {
            let mut a = Agent::<f32>::new(AgentConfig::from_run(&c, index));
            // A target network unlike the online one, so that a mix-up shows.
            a.target.fc1.weight.value.iter_mut().for_each(|w| *w *= 0.5);
            let mut kept = Vec::new();
            for e in 0..3 {
                let id = EpisodeId::train(e);
                a.begin_episode(id, true);
                for s in 0..a.config.slots {
                    a.act(&obs(a.config.obs_dim, s + 7 * e as usize)).unwrap();
                }
                kept.push(
                    a.end_episode()
                        .unwrap()
                        .expect("a training episode's values"),
                );
            }
            a.begin_episode(EpisodeId::eval(0), false);
            for s in 0..a.config.slots {
                a.act(&obs(a.config.obs_dim, s)).unwrap();
            }
            assert_eq!(a.end_episode().unwrap(), None);
            // One episode, and three in one batch (batch-major: the episodes one after
            // another).
            let one = a.update_forward(&[EpisodeId::train(1)]).unwrap();
            assert_eq!(one, kept[1], "{algo:?} agent {index}");
            let ids: Vec<_> = (0..3).map(EpisodeId::train).collect();
            let all = a.update_forward(&ids).unwrap();
            let cat = |f: fn(&armarl_agents::AgentTensors<f32>) -> &Vec<f32>| {
                kept.iter().flat_map(|k| f(k).clone()).collect::<Vec<_>>()
            };
            assert_eq!(all.q_taken, cat(|k| &k.q_taken), "{algo:?} agent {index}");
            assert_eq!(all.chi, cat(|k| &k.chi));
            assert_eq!(all.q_target, cat(|k| &k.q_target));
            assert_eq!(all.chi_target, cat(|k| &k.chi_target));
        }
    }
}

/// `learning.port_level`: a fresh passive agent prefers the port whose received level is
/// nearest `port_level_start_db`, not its strongest, on the world's own observations.
#[test]
fn a_fresh_port_scorer_prefers_the_port_nearest_its_start_level() {
    use armarl_protocol::config::MovementMode;
    use armarl_sim_world::observe::gain_db;
    use armarl_sim_world::{World, WorldParams};
    let mut c = RunConfig::default_preset();
    c.learning.movement = MovementMode::Straight;
    assert!(c.learning.port_level);
    let params = WorldParams::new(&c).unwrap();
    let mut world = World::for_episode(params, &c.seeds, EpisodeId::eval(0));
    let mut agents: Vec<Agent<f32>> = (0..5)
        .map(|k| Agent::new(AgentConfig::from_run(&c, k)))
        .collect();
    for a in &mut agents {
        a.begin_episode(EpisodeId::eval(0), false);
    }
    let (mut nearest_taken, mut strongest_differs) = (0, 0);
    while !world.is_done() {
        let obs = world.observations();
        let actions: Vec<u64> = agents
            .iter_mut()
            .zip(&obs)
            .map(|(a, o)| a.act(o).unwrap())
            .collect();
        for (k, &action) in actions.iter().enumerate().skip(1) {
            let port = world
                .params()
                .actions
                .decode(k, action)
                .unwrap()
                .port
                .unwrap();
            let gains = &world.state().channels[k - 1].port_gain;
            let off = |n: usize| (gain_db(gains[n]) - c.learning.port_level_start_db).abs();
            let nearest = (0..gains.len())
                .min_by(|&a, &b| off(a).total_cmp(&off(b)))
                .unwrap();
            nearest_taken += usize::from(port == nearest);
            strongest_differs += usize::from(port != world.state().channels[k - 1].best_port());
        }
        world.step(&actions).unwrap();
    }
    let slots = 4 * c.motion.episode_slots;
    assert_eq!(
        nearest_taken, slots,
        "every greedy port is the one nearest the level"
    );
    assert!(
        strongest_differs > slots / 2,
        "and mostly not the strongest: {strongest_differs}"
    );
}
