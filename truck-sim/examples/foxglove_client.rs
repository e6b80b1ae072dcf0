//! A Foxglove WebSocket client for `truck-sim run --foxglove`: connects to ADDR (waiting for
//! the server up to 30 s), subscribes to every advertised channel, reads until the run ends
//! and the server closes, and prints what each channel delivered. It stands in for Foxglove
//! Studio where there is no display (the README's step figures with one client connected) and
//! checks a server by hand:
//!
//! ```text
//! cargo run --release --example foxglove_client -- 127.0.0.1:8765
//! ```

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

fn main() {
    let addr = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "127.0.0.1:8765".into());
    let t0 = Instant::now();
    let stream = loop {
        match TcpStream::connect(&addr) {
            Ok(s) => break s,
            Err(e) if t0.elapsed() > Duration::from_secs(30) => {
                eprintln!("foxglove_client: {addr}: {e}");
                std::process::exit(1);
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    };
    let mut req = format!("ws://{addr}/")
        .into_client_request()
        .expect("a WebSocket URL");
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().expect("a header value"),
    );
    let (mut ws, _) = tungstenite::client(req, stream).unwrap_or_else(|e| {
        eprintln!("foxglove_client: handshake with {addr}: {e}");
        std::process::exit(1);
    });
    // Subscription id = channel id; topic, messages, bytes, first and last log time.
    let mut topics: BTreeMap<u64, (String, u64, u64, u64, u64)> = BTreeMap::new();
    loop {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap_or_default();
                match v["op"].as_str() {
                    Some("serverInfo") => eprintln!("foxglove_client: connected to {}", v["name"]),
                    Some("advertise") => {
                        let channels = v["channels"].as_array().cloned().unwrap_or_default();
                        let subs: Vec<serde_json::Value> = channels
                            .iter()
                            .filter_map(|c| {
                                let id = c["id"].as_u64()?;
                                let topic = c["topic"].as_str()?.to_string();
                                topics.insert(id, (topic, 0, 0, 0, 0));
                                Some(serde_json::json!({"id": id, "channelId": id}))
                            })
                            .collect();
                        let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                        if let Err(e) = ws.send(Message::text(msg.to_string())) {
                            eprintln!("foxglove_client: subscribe: {e}");
                            std::process::exit(1);
                        }
                    }
                    _ => eprintln!("foxglove_client: {v}"),
                }
            }
            Ok(Message::Binary(b)) if b.len() >= 13 && b[0] == 0x01 => {
                let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes")) as u64;
                let t = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
                if let Some(e) = topics.get_mut(&sub) {
                    if e.1 == 0 {
                        e.3 = t;
                    }
                    e.1 += 1;
                    e.2 += (b.len() - 13) as u64;
                    e.4 = t;
                }
            }
            Ok(_) => {}
            Err(tungstenite::Error::ConnectionClosed) => break,
            Err(e) => {
                eprintln!("foxglove_client: {e}");
                break;
            }
        }
    }
    let (mut n, mut bytes) = (0, 0);
    for (topic, count, b, first, last) in topics.values() {
        println!(
            "{topic:<20} {count:>7} messages {:>9.3} MB  log time {:.3} s",
            *b as f64 / 1e6,
            last.saturating_sub(*first) as f64 * 1e-9
        );
        n += count;
        bytes += b;
    }
    println!(
        "foxglove_client: {n} messages, {:.2} MB on {} channels",
        bytes as f64 / 1e6,
        topics.len()
    );
}
