// Lockstep ping-pong over iceoryx2 publish-subscribe + event services.
// Usage:
//   pingpong ponger [--big] [--buf N] [--secs S]
//   pingpong pinger lockstep N [--big] [--buf N]
//   pingpong pinger burst N [--buf N]
use core::mem::MaybeUninit;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

const SMALL: usize = 1024;
const BIG: usize = 4 * 1024 * 1024;

#[derive(Debug, ZeroCopySend)]
#[repr(C)]
pub struct Msg<const N: usize> {
    seq: u64,
    data: [u8; N],
}

type Res<T> = Result<T, Box<dyn std::error::Error>>;

struct Opts {
    big: bool,
    buf: Option<usize>,
    secs: u64,
    wait_us: u64,
}

fn parse_opts(args: &[String]) -> Opts {
    let mut o = Opts { big: false, buf: None, secs: 600, wait_us: 1000 };
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--big" => o.big = true,
            "--buf" => { i += 1; o.buf = Some(args[i].parse().unwrap()); }
            "--secs" => { i += 1; o.secs = args[i].parse().unwrap(); }
            "--wait-us" => { i += 1; o.wait_us = args[i].parse().unwrap(); }
            _ => {}
        }
        i += 1;
    }
    o
}

struct Ports<const N: usize> {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, Msg<N>, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, Msg<N>, ()>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
}

fn pubsub<const N: usize>(
    node: &Node<ipc::Service>,
    name: &str,
    buf: Option<usize>,
) -> Res<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, Msg<N>, ()>> {
    let b = node.service_builder(&name.try_into()?).publish_subscribe::<Msg<N>>();
    let b = match buf { Some(n) => b.subscriber_max_buffer_size(n), None => b };
    Ok(b.open_or_create()?)
}

fn ports<const N: usize>(node: &Node<ipc::Service>, tx: &str, rx: &str, buf: Option<usize>) -> Res<Ports<N>> {
    let txs = pubsub::<N>(node, tx, buf)?;
    let rxs = pubsub::<N>(node, rx, buf)?;
    let txe = node.service_builder(&tx.try_into()?).event().open_or_create()?;
    let rxe = node.service_builder(&rx.try_into()?).event().open_or_create()?;
    Ok(Ports {
        publisher: txs.publisher_builder().create()?,
        notifier: txe.notifier_builder().create()?,
        subscriber: rxs.subscriber_builder().create()?,
        listener: rxe.listener_builder().create()?,
    })
}

fn send<const N: usize>(p: &Ports<N>, seq: u64) -> Res<()> {
    let mut s = p.publisher.loan_uninit()?;
    unsafe {
        let m: *mut Msg<N> = (s.payload_mut() as *mut MaybeUninit<Msg<N>>).cast();
        core::ptr::addr_of_mut!((*m).seq).write(seq);
        core::ptr::addr_of_mut!((*m).data).cast::<u8>().write_bytes((seq & 0xff) as u8, N);
        let s = s.assume_init();
        s.send()?;
    }
    p.notifier.notify()?;
    Ok(())
}

fn names(big: bool) -> (&'static str, &'static str) {
    if big { ("bigping", "bigpong") } else { ("ping", "pong") }
}

fn ponger<const N: usize>(o: &Opts) -> Res<()> {
    let node = NodeBuilder::new().create::<ipc::Service>()?;
    let (ping, pong) = names(o.big);
    let p = ports::<N>(&node, pong, ping, o.buf)?;
    eprintln!("ponger ready ({ping}->{pong}, payload {} bytes)", core::mem::size_of::<Msg<N>>());
    let end = Instant::now() + Duration::from_secs(o.secs);
    let mut answered = 0u64;
    while Instant::now() < end {
        p.listener.timed_wait(|_| {}, Duration::from_micros(o.wait_us))?;
        while let Some(s) = p.subscriber.receive()? {
            let seq = s.payload().seq;
            let ok = s.payload().data[N - 1] == (seq & 0xff) as u8;
            drop(s);
            if !ok { eprintln!("corrupt payload seq {seq}"); }
            send(&p, seq)?;
            answered += 1;
        }
    }
    eprintln!("ponger answered {answered}");
    Ok(())
}

fn drain<const N: usize>(p: &Ports<N>, got: &mut impl FnMut(u64)) -> Res<()> {
    while let Some(s) = p.subscriber.receive()? {
        got(s.payload().seq);
    }
    Ok(())
}

fn stats(label: &str, mut v: Vec<f64>) {
    if v.is_empty() { println!("{label}: no samples"); return; }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let pct = |p: f64| v[(((v.len() - 1) as f64) * p).round() as usize];
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "{label}: n={} min={:.3}ms median={:.3}ms p95={:.3}ms p99={:.3}ms max={:.3}ms mean={:.3}ms",
        v.len(), v[0], pct(0.5), pct(0.95), pct(0.99), v[v.len() - 1], mean
    );
}

fn pinger<const N: usize>(mode: &str, n: u64, o: &Opts) -> Res<()> {
    let node = NodeBuilder::new().create::<ipc::Service>()?;
    let (ping, pong) = names(o.big);
    let p = ports::<N>(&node, ping, pong, o.buf)?;
    let wait = Duration::from_micros(o.wait_us);
    // Warm-up: ping until the first pong comes back (discovery through the tunnel).
    let t0 = Instant::now();
    let warm = u64::MAX - 1;
    let mut ok = false;
    'w: while t0.elapsed() < Duration::from_secs(60) {
        send(&p, warm)?;
        let t = Instant::now();
        while t.elapsed() < Duration::from_millis(500) {
            p.listener.timed_wait(|_| {}, wait)?;
            let mut hit = false;
            drain(&p, &mut |s| if s == warm { hit = true })?;
            if hit { ok = true; break 'w; }
        }
    }
    if !ok { println!("warm-up: no pong within 60s"); return Ok(()); }
    println!("warm-up: first pong after {:.1} ms", t0.elapsed().as_secs_f64() * 1e3);
    // Let stragglers arrive and discard them.
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(1500) { p.listener.timed_wait(|_| {}, wait)?; drain(&p, &mut |_| {})?; }

    match mode {
        "lockstep" => {
            let mut rtts = Vec::new();
            let mut lost = 0;
            for i in 0..n {
                let t = Instant::now();
                send(&p, i)?;
                let mut done = false;
                while !done && t.elapsed() < Duration::from_secs(5) {
                    p.listener.timed_wait(|_| {}, wait)?;
                    drain(&p, &mut |s| if s == i { done = true })?;
                }
                if done { rtts.push(t.elapsed().as_secs_f64() * 1e3); } else { lost += 1; }
            }
            stats(&format!("lockstep payload={}B", core::mem::size_of::<Msg<N>>()), rtts);
            println!("lost (no pong within 5s): {lost}");
        }
        "burst" => {
            let mut seen = vec![false; n as usize];
            let t = Instant::now();
            let mut send_err = 0;
            for i in 0..n {
                if send(&p, i).is_err() { send_err += 1; }
                drain(&p, &mut |s| if s < n { seen[s as usize] = true })?;
            }
            let sent_ms = t.elapsed().as_secs_f64() * 1e3;
            let mut last = 0.0;
            while t.elapsed() < Duration::from_secs(10) {
                p.listener.timed_wait(|_| {}, wait)?;
                let before = seen.iter().filter(|x| **x).count();
                drain(&p, &mut |s| if s < n { seen[s as usize] = true })?;
                if seen.iter().filter(|x| **x).count() > before { last = t.elapsed().as_secs_f64() * 1e3; }
                if seen.iter().all(|x| *x) { break; }
            }
            let got = seen.iter().filter(|x| **x).count();
            println!("burst: sent {n} in {sent_ms:.2} ms (send errors {send_err}), pongs back {got}/{n} (lost {}), last pong at {last:.1} ms", n as usize - got);
            let missing: Vec<usize> = seen.iter().enumerate().filter(|(_, x)| !**x).map(|(i, _)| i).take(20).collect();
            println!("first missing seqs: {missing:?}");
        }
        _ => println!("unknown mode"),
    }
    Ok(())
}

fn main() -> Res<()> {
    set_log_level_from_env_or(LogLevel::Warn);
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(|s| s.as_str()) {
        Some("ponger") => {
            let o = parse_opts(&args[2..]);
            if o.big { ponger::<BIG>(&o) } else { ponger::<SMALL>(&o) }
        }
        Some("pinger") => {
            let mode = args[2].clone();
            let n: u64 = args[3].parse()?;
            let o = parse_opts(&args[4..]);
            if o.big { pinger::<BIG>(&mode, n, &o) } else { pinger::<SMALL>(&mode, n, &o) }
        }
        _ => { eprintln!("usage: pingpong ponger|pinger ..."); Ok(()) }
    }
}
