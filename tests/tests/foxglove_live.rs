//! `truck-sim run --foxglove ADDR` (issue 18): a WebSocket client speaking the Foxglove
//! WebSocket protocol (`foxglove.websocket.v1`) connects to a realtime run, gets `serverInfo`
//! and one `advertise` with every channel of `run.mcap` (same topics, schema names and
//! schemas), subscribes to `/truth` and receives its messages with its subscription id,
//! increasing log times and the very bytes `run.mcap` holds for them, none missing from its
//! subscription on; then `/scene/static`, sent once at the start of the run, which the server
//! sends again to the late subscriber. The run ends normally and closes the connection. An
//! address that cannot be bound stops the run before it starts, with exit code 2.
//!
//! Every wait is bounded by a watchdog (a hang detector, not a timing check).
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tests::*;
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

/// The two tests run one at a time: `free_port` lets its port go before truck-sim binds it, and
/// the other test's `bind(":0")` could be handed that same port in between (seen once in
/// session 15: the run exited 2 on "address in use" and the client, connected to the other
/// test's listener, was reset when that test ended).
static PORTS: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A port nobody listens on now.
fn free_port() -> u16 {
    let l = TcpListener::bind("127.0.0.1:0").expect("a free port");
    l.local_addr().expect("its address").port()
}

/// The shipped `straight` scenario cut to `secs` of sim time (the run ends with `timeout`),
/// written into `dir`: a realtime run that lasts a few seconds.
fn short_straight(dir: &Path, secs: f64) -> PathBuf {
    let text = std::fs::read_to_string(scenario("straight")).expect("straight.toml");
    let cut = text.replace("duration_s = 60.0", &format!("duration_s = {secs:.1}"));
    assert_ne!(cut, text, "straight.toml no longer says duration_s = 60.0");
    std::fs::create_dir_all(dir).unwrap();
    let file = dir.join("straight_short.toml");
    std::fs::write(&file, cut).unwrap();
    file
}

/// Kills the run if the test fails half-way, so no process outlives it.
struct Run(Child);

impl Drop for Run {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Connects to the server at `port` once it listens (while `run` lives), offering the
/// Foxglove subprotocol.
fn connect(port: u16, run: &mut Run) -> WebSocket<TcpStream> {
    let t0 = Instant::now();
    let stream = loop {
        if let Ok(s) = TcpStream::connect(("127.0.0.1", port)) {
            break s;
        }
        if let Some(s) = run.0.try_wait().unwrap() {
            panic!("truck-sim ended ({s}) before its foxglove server took a connection");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "nothing listens on port {port}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    // A read that waits this long means the server hangs.
    stream
        .set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    let mut req = format!("ws://127.0.0.1:{port}/")
        .into_client_request()
        .unwrap();
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let (ws, resp) = tungstenite::client(req, stream).expect("a WebSocket handshake");
    assert_eq!(
        resp.headers()
            .get("Sec-WebSocket-Protocol")
            .map(|v| v.to_str().unwrap()),
        Some("foxglove.websocket.v1"),
        "the server selects the Foxglove subprotocol"
    );
    ws
}

/// The next text message, as JSON.
fn read_json(ws: &mut WebSocket<TcpStream>) -> serde_json::Value {
    match ws.read().expect("a message") {
        Message::Text(t) => serde_json::from_str(t.as_str()).expect("a JSON text message"),
        m => panic!("expected a JSON text message, got {m:?}"),
    }
}

/// One message-data frame: subscription id, log time [ns], payload.
fn message_data(bytes: &[u8]) -> (u32, u64, Vec<u8>) {
    assert!(
        bytes.len() > 13,
        "a message-data frame of {} bytes",
        bytes.len()
    );
    assert_eq!(bytes[0], 0x01, "opcode of message data");
    let sub = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
    let t = u64::from_le_bytes(bytes[5..13].try_into().unwrap());
    (sub, t, bytes[13..].to_vec())
}

fn subscribe(ws: &mut WebSocket<TcpStream>, id: u32, channel: u64) {
    let msg = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{"id": id, "channelId": channel}],
    });
    ws.send(Message::text(msg.to_string())).unwrap();
}

/// The messages of `topic` in `dir/run.mcap`: log time and payload, in file order.
fn mcap_messages(dir: &Path, topic: &str) -> Vec<(u64, Vec<u8>)> {
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    mcap::MessageStream::new(&bytes)
        .expect("an MCAP file")
        .map(|m| m.expect("a readable message"))
        .filter(|m| m.channel.topic == topic)
        .map(|m| (m.log_time, m.data.to_vec()))
        .collect()
}

const TRUTH_SUB: u32 = 7;
const STATIC_SUB: u32 = 8;

#[test]
fn a_client_subscribes_to_one_channel_of_a_realtime_run_and_gets_run_mcaps_bytes() {
    let _one_at_a_time = PORTS.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("foxglove-live");
    let file = short_straight(&out_dir("foxglove-live-scenario"), 4.0);
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let mut run = Run(Command::new(bin_dir().join("truck-sim"))
        .args([
            "run",
            file.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--realtime",
            "--foxglove",
            &addr,
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start truck-sim"));
    let mut ws = connect(port, &mut run);

    let info = read_json(&mut ws);
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert!(
        info["name"].as_str().unwrap().contains("straight"),
        "{info}"
    );
    assert!(info["capabilities"].is_array(), "{info}");

    let adv = read_json(&mut ws);
    assert_eq!(adv["op"], "advertise", "{adv}");
    let channels = adv["channels"].as_array().expect("channels");
    let mut topics: Vec<(String, String)> = Vec::new();
    let mut ids = Vec::new();
    for c in channels {
        assert_eq!(c["encoding"], "json", "{c}");
        assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
        let schema: serde_json::Value =
            serde_json::from_str(c["schema"].as_str().expect("a schema string"))
                .expect("a JSON schema");
        assert_eq!(schema["title"], c["schemaName"], "{c}");
        topics.push((
            c["topic"].as_str().unwrap().to_string(),
            c["schemaName"].as_str().unwrap().to_string(),
        ));
        ids.push(c["id"].as_u64().expect("a channel id"));
    }
    topics.sort();
    let want = mcap_channels_sorted();
    assert_eq!(topics, want, "the advertised channels are run.mcap's");
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), MCAP_CHANNELS.len(), "channel ids are unique");
    let id_of = |topic: &str| {
        channels
            .iter()
            .find(|c| c["topic"] == topic)
            .and_then(|c| c["id"].as_u64())
            .unwrap()
    };

    // One channel: /truth, every plant period.
    subscribe(&mut ws, TRUTH_SUB, id_of("/truth"));
    let mut truth: Vec<(u64, Vec<u8>)> = Vec::new();
    let mut statics: Vec<(u64, Vec<u8>)> = Vec::new();
    let mut closed = false;
    while !closed {
        match ws.read() {
            Ok(Message::Binary(b)) => {
                let (sub, t, payload) = message_data(&b);
                match sub {
                    TRUTH_SUB => truth.push((t, payload)),
                    STATIC_SUB => statics.push((t, payload)),
                    _ => panic!("a frame of subscription {sub}, which this client never made"),
                }
                // Several frames in: a second subscription, to a channel sent once.
                if sub == TRUTH_SUB && truth.len() == 10 {
                    subscribe(&mut ws, STATIC_SUB, id_of("/scene/static"));
                }
            }
            Ok(Message::Close(_)) => {}
            Ok(Message::Text(t)) => panic!("unexpected status from the server: {t}"),
            Ok(_) => {}
            Err(tungstenite::Error::ConnectionClosed) => closed = true,
            Err(e) => panic!("reading from the server: {e}"),
        }
    }
    assert!(
        truth.len() >= 10,
        "only {} /truth frames before the run ended",
        truth.len()
    );
    for w in truth.windows(2) {
        assert!(
            w[0].0 <= w[1].0,
            "log times go back: {} then {}",
            w[0].0,
            w[1].0
        );
        let t_s = |p: &[u8]| -> f64 {
            let j: serde_json::Value = serde_json::from_slice(p).expect("JSON payload");
            j["t_s"].as_f64().expect("t_s")
        };
        assert!(t_s(&w[0].1) < t_s(&w[1].1), "sim time does not advance");
    }
    assert!(truth[0].0 < truth[truth.len() - 1].0);

    // The run ends normally: exit 0, its files, the server's last line.
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = run.0.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "truck-sim hangs");
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = {
        let mut o = String::new();
        let mut e = String::new();
        use std::io::Read;
        run.0.stdout.take().unwrap().read_to_string(&mut o).unwrap();
        run.0.stderr.take().unwrap().read_to_string(&mut e).unwrap();
        o + &e
    };
    assert!(status.success(), "{status}: {out}");
    assert!(
        out.contains(&format!("foxglove: serving 18 channels on ws://{addr}")),
        "{out}"
    );
    assert!(out.contains("foxglove: 1 client, "), "{out}");
    assert!(out.contains(", 0 dropped"), "{out}");
    assert_eq!(report(&dir)["mode"], "realtime");

    // The frames are run.mcap's messages, byte for byte and log time for log time, every one
    // from the subscription to the end of the run.
    let file_truth = mcap_messages(&dir, "/truth");
    let first = file_truth
        .iter()
        .position(|m| *m == truth[0])
        .expect("the first live /truth message is in run.mcap");
    same_messages("/truth", &truth, &file_truth[first..]);
    same_messages(
        "/scene/static (sent again to the late subscriber)",
        &statics,
        &mcap_messages(&dir, "/scene/static"),
    );
}

/// The live messages are the file's, one for one (log time and bytes); the message says
/// where they part, not every byte.
fn same_messages(what: &str, live: &[(u64, Vec<u8>)], file: &[(u64, Vec<u8>)]) {
    assert_eq!(
        live.len(),
        file.len(),
        "{what}: {} messages live, {} in run.mcap",
        live.len(),
        file.len()
    );
    if let Some(i) = (0..live.len()).find(|&i| live[i] != file[i]) {
        panic!(
            "{what}: message {i} differs: live at {} ns {:?}, run.mcap at {} ns {:?}",
            live[i].0,
            String::from_utf8_lossy(&live[i].1),
            file[i].0,
            String::from_utf8_lossy(&file[i].1)
        );
    }
}

/// An address that cannot be bound: exit 2 before anything starts, with the address and the
/// reason on stderr.
#[test]
fn an_address_in_use_stops_the_run_with_exit_2() {
    let _one_at_a_time = PORTS.lock().unwrap_or_else(|e| e.into_inner());
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let dir = out_dir("foxglove-in-use");
    let o = truck_sim(
        &[
            "run",
            scenario("straight").to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--foxglove",
            &addr,
        ],
        Duration::from_secs(60),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&addr) && stderr.contains("cannot listen"),
        "{stderr}"
    );
    assert!(!dir.join("report.json").exists());
}
