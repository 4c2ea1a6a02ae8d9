use super::{Endpoint, Shape};
use crate::ids::RunId;

/// Room for a replacement subscriber beside the current one.
const POINT: Shape = Shape {
    subscribers: 2,
    depth: 4,
};

fn point(run: RunId, tail: &str) -> Endpoint {
    Endpoint {
        name: format!("armarl/{run}/{tail}"),
        shape: POINT,
    }
}

/// To every agent (and a replacement for each).
fn broadcast(run: RunId, tail: &str, agents: usize) -> Endpoint {
    Endpoint {
        shape: Shape {
            subscribers: 2 * agents,
            depth: 4,
        },
        ..point(run, tail)
    }
}

/// A role's hello and acknowledgements to the BS (`world` or `agent/<k>`).
pub fn status(run: RunId, role: &str) -> Endpoint {
    point(run, &format!("status/{role}"))
}
/// The BS's answers and commands to one role.
pub fn control(run: RunId, role: &str) -> Endpoint {
    point(run, &format!("control/{role}"))
}
pub fn obs(run: RunId, k: usize) -> Endpoint {
    point(run, &format!("obs/{k}"))
}
pub fn action(run: RunId, k: usize) -> Endpoint {
    point(run, &format!("action/{k}"))
}
/// Every slot's reports of an episode may be unread at once.
pub fn reports(run: RunId, slots: usize) -> Endpoint {
    Endpoint {
        shape: Shape {
            subscribers: 2,
            depth: slots + 2,
        },
        ..point(run, "reports")
    }
}
pub fn estimate(run: RunId, agents: usize) -> Endpoint {
    broadcast(run, "estimate", agents)
}
pub fn update(run: RunId, agents: usize) -> Endpoint {
    broadcast(run, "update", agents)
}
pub fn tensors(run: RunId, k: usize) -> Endpoint {
    point(run, &format!("tensors/{k}"))
}
/// Agent k's values of each training episode, with `learning.split = "acting"`.
pub fn acting(run: RunId, k: usize) -> Endpoint {
    point(run, &format!("acting/{k}"))
}
pub fn grads(run: RunId, k: usize) -> Endpoint {
    point(run, &format!("grads/{k}"))
}
pub fn progress(run: RunId) -> Endpoint {
    Endpoint {
        shape: Shape {
            subscribers: 2,
            depth: 256,
        },
        ..point(run, "progress")
    }
}
/// `armarl swap` → the launcher.
pub fn swap_request(run: RunId) -> Endpoint {
    point(run, "swap/request")
}
/// The launcher → `armarl swap`.
pub fn swap_reply(run: RunId) -> Endpoint {
    point(run, "swap/reply")
}
/// The event service paired with a data service.
pub fn event(data: &str) -> String {
    format!("{data}/event")
}
/// The role name of agent k in status/control names.
pub fn agent_role(k: usize) -> String {
    format!("agent/{k}")
}
pub const WORLD_ROLE: &str = "world";
/// The BS's iceoryx2 node name: what the other roles watch for its death.
pub const BS_NODE: &str = "bs";
/// The node name of an `armarl swap` tool.
pub const SWAP_NODE: &str = "swap";
