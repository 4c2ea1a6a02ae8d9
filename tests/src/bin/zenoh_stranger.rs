//! A Zenoh client without credentials, for the cross-host tests: it tries to join the
//! cluster at ENDPOINT and to say hello as agent 1 of run RUN_ID.
//!
//! `zenoh-stranger ENDPOINT RUN_ID`: exits 0 and prints `refused: …` if the listener
//! refused it, 1 if it got in (it then sends what a stranger would).

use zenoh::Wait;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let [_, endpoint, run] = &args[..] else {
        eprintln!("usage: zenoh-stranger ENDPOINT RUN_ID");
        std::process::exit(2);
    };
    let mut c = zenoh::Config::default();
    let json = |s: &str| serde_json::to_string(s).expect("a string serialises");
    for (key, value) in [
        ("mode", json("client")),
        ("connect/endpoints", format!("[{}]", json(endpoint))),
        ("connect/timeout_ms", "3000".to_string()),
        ("scouting/multicast/enabled", "false".to_string()),
    ] {
        c.insert_json5(key, &value).expect("a valid Zenoh config");
    }
    match zenoh::open(c).wait() {
        Err(e) => {
            println!("refused: {e}");
        }
        Ok(session) => {
            let key = format!("armarl/{run}/status/agent/1");
            let _ = session.put(key, vec![0u8; 112]).wait();
            println!("admitted");
            std::process::exit(1);
        }
    }
}
