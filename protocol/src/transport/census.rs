//! The run's nodes, alive and dead, under the run's prefix.

use super::*;

/// The iceoryx2 config of a run: every file under the run's prefix.
pub(super) fn run_config(run: RunId) -> Result<Config, TransportError> {
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(run.shm_prefix().as_bytes()).map_err(setup_error(run, "the prefix"))?;
    // Dead nodes are removed only by an explicit census (the BS's watch, the launcher's
    // sweep), never as a side effect of a node being created or dropped or a service being
    // opened. Otherwise the first peer to exit after a SIGKILL removes the dead node, and
    // the peers still watching for it never see it die.
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    Ok(config)
}

/// The nodes of a run, by name (`?pid` for unnamed ones).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Census {
    pub alive: Vec<String>,
    /// Dead nodes found ([`census`] removes their stale resources, [`nodes`] leaves them).
    pub dead: Vec<String>,
}

/// Lists the nodes of run `run` and cleans up the dead ones.
pub fn census<S: Service>(run: RunId) -> Result<Census, TransportError> {
    census_of::<S>(run, true)
}

/// Lists the nodes of run `run` and leaves the dead ones as they are: a run with live
/// nodes may have a BS watching for its dead peers, which it notices only while they are
/// listed dead ([`census_of`]).
pub fn nodes<S: Service>(run: RunId) -> Result<Census, TransportError> {
    census_of::<S>(run, false)
}

/// Lists the nodes of run `run`; with `clean`, removes the dead ones' stale resources (then
/// the next census no longer lists them).
pub(super) fn census_of<S: Service>(run: RunId, clean: bool) -> Result<Census, TransportError> {
    let config = run_config(run)?;
    let mut out = Census::default();
    let label = |d: &Option<iceoryx2::node::NodeDetails>| match d {
        Some(d) if !d.name().as_str().is_empty() => {
            format!("{} (pid {})", d.name().as_str(), d.process_id().value())
        }
        Some(d) => format!("pid {}", d.process_id().value()),
        None => "a node".to_string(),
    };
    Node::<S>::list(&config, |state| {
        match state {
            NodeState::Alive(v) => out.alive.push(label(v.details())),
            NodeState::Dead(v) => {
                let name = label(v.details());
                if clean {
                    let _ = v.try_remove_stale_resources();
                }
                out.dead.push(name);
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(setup_error(run, "listing nodes"))?;
    Ok(out)
}
