//! A TCP relay that delays every byte by a fixed time in each direction, for the
//! cross-host tests: this machine's kernel has no `netem` qdisc, so the link's delay is
//! added here, between a role and the address it connects to.
//!
//! `delay-relay LISTEN_ADDR TARGET_ADDR DELAY_MS`: accepts connections on LISTEN_ADDR and
//! joins each to a new connection to TARGET_ADDR. What one side sends is read as it comes,
//! stamped, and written to the other side DELAY_MS after it was read, in order, so the
//! delay adds to each message's time without limiting the throughput. Prints `listening`
//! once it accepts. Counts the bytes it carried to stderr when a connection ends.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn pump(mut from: TcpStream, mut to: TcpStream, delay: Duration, what: String) {
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    let writer = std::thread::spawn(move || {
        let mut carried = 0u64;
        for (due, bytes) in rx {
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            if to.write_all(&bytes).is_err() {
                break;
            }
            carried += bytes.len() as u64;
        }
        let _ = to.shutdown(Shutdown::Write);
        eprintln!("{what}: {carried} bytes");
    });
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                if tx
                    .send((Instant::now() + delay, buf[..n].to_vec()))
                    .is_err()
                {
                    break;
                }
            }
        }
    }
    drop(tx);
    let _ = writer.join();
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let [_, listen, target, delay_ms] = &args[..] else {
        eprintln!("usage: delay-relay LISTEN_ADDR TARGET_ADDR DELAY_MS");
        std::process::exit(2);
    };
    let delay = match delay_ms.parse::<u64>() {
        Ok(ms) => Duration::from_millis(ms),
        Err(e) => {
            eprintln!("DELAY_MS {delay_ms}: {e}");
            std::process::exit(2);
        }
    };
    let listener = match TcpListener::bind(listen) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("binding {listen}: {e}");
            std::process::exit(1);
        }
    };
    println!("listening");
    for (n, client) in listener.incoming().enumerate() {
        let Ok(client) = client else { continue };
        let Ok(server) = TcpStream::connect(target) else {
            eprintln!("connection {n}: cannot reach {target}");
            continue;
        };
        let _ = (client.set_nodelay(true), server.set_nodelay(true));
        let (c2, s2) = match (client.try_clone(), server.try_clone()) {
            (Ok(c), Ok(s)) => (c, s),
            _ => continue,
        };
        std::thread::spawn(move || pump(client, server, delay, format!("connection {n} up")));
        std::thread::spawn(move || pump(s2, c2, delay, format!("connection {n} down")));
    }
}
