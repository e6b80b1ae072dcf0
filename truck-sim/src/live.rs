//! `truck-sim run --foxglove [ADDR]`: the channels of `run.mcap`, live, over the Foxglove
//! WebSocket protocol (subprotocol `foxglove.websocket.v1`: `serverInfo` and `advertise` on
//! connection, `subscribe` / `unsubscribe` from the client, binary message data: opcode 1,
//! subscription id u32, log time u64 [ns], payload), so Foxglove Studio can watch a run.
//!
//! The recorder hands each message it drains to [`Live::send`], which moves a copy into a
//! bounded queue and never waits: with the queue full the message is dropped and counted. One
//! server thread takes them, encodes each with `mcap_out`'s [`Encoder`] (the same JSON as
//! `run.mcap`, byte for byte, with the same log time: sim time in lockstep, the recorder's
//! wall-clock receipt in realtime) and writes it to every client subscribed to its channel.
//! Sockets are non-blocking and each client's write buffer is bounded, so a client that reads
//! too slowly (or not at all) loses messages, counted per client, and holds back neither the
//! other clients nor the recorder; the recorder in turn holds back the controller in nothing
//! (iceoryx2 publishers wait on a full recorder queue, so the recorder loop must not wait).
//! `/scene/static`, `/scene/map` and `/scene/path` are sent only when they change, so the
//! server keeps the last message of each and sends it to a client when it subscribes.

use crate::mcap_out::{self, Ch, Encoder, Sink, Stamp, CHANNEL_COUNT};
use config::Loaded;
use ipc_types::can::{CanFrame, FRAMES_PER_COMMAND};
use ipc_types::{
    Actuation, ControllerState, ControllerTiming, PathMsg, PlanRequest, PlannerTiming, PlantTiming,
    SensorFrame, Truth,
};
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::handshake::server::{Callback, ErrorResponse, Request, Response, ServerHandshake};
use tungstenite::handshake::{HandshakeError, MidHandshake};
use tungstenite::http::{HeaderValue, StatusCode};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// Where `--foxglove` without an address listens.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// The WebSocket subprotocol of the Foxglove WebSocket protocol, version 1.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Messages the recorder may be ahead of the server thread (a few seconds of a realtime run).
const QUEUE_MESSAGES: usize = 4096;
/// Bytes a client may be behind before its messages are dropped.
const CLIENT_BUFFER_BYTES: usize = 16 << 20;
/// How long the server thread waits for the recorder before it looks at its sockets again.
const POLL: Duration = Duration::from_millis(5);
/// Messages encoded between two looks at the sockets.
const BATCH: usize = 256;
/// A connection that has not finished its WebSocket handshake by then is dropped.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);
/// At the end of the run, how long the clients get to take what is buffered for them.
const CLOSE_TIMEOUT: Duration = Duration::from_secs(1);
/// Opcode of a binary message-data frame.
const OP_MESSAGE_DATA: u8 = 0x01;

/// One drained message, as the recorder hands it over.
pub enum Msg {
    /// A sensor frame.
    Sensors(Box<SensorFrame>),
    /// A command and the CAN frames the recorder sent for it.
    Actuation(Actuation, [CanFrame; FRAMES_PER_COMMAND]),
    /// A plan request.
    PlanRequest(Box<PlanRequest>),
    /// A planner answer.
    Path(Box<PathMsg>),
    /// A controller state.
    ControllerState(Box<ControllerState>),
    /// A truth message.
    Truth(Box<Truth>),
    /// A controller timing.
    ControllerTiming(ControllerTiming),
    /// A planner timing.
    PlannerTiming(PlannerTiming),
    /// A plant timing.
    PlantTiming(PlantTiming),
}

/// What the server did, for the run's last lines.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    /// Clients that completed the handshake.
    pub clients: u64,
    /// Message-data frames written to clients (all clients).
    pub sent: u64,
    /// Messages the recorder dropped because the server thread's queue was full.
    pub queue_drops: u64,
    /// Message-data frames dropped because a client's write buffer was full (all clients).
    pub client_drops: u64,
}

/// The running server, as the recorder sees it.
pub struct Live {
    tx: Option<SyncSender<(Stamp, Msg)>>,
    thread: Option<JoinHandle<Stats>>,
    addr: SocketAddr,
    queue_drops: u64,
}

impl Live {
    /// Listens on `addr` and starts the server thread for a run of `loaded`; `wall_clock`:
    /// log times are the recorder's wall-clock receipts (a realtime run). The error names the
    /// address and why it cannot be bound.
    pub fn start(addr: &str, loaded: &Loaded, wall_clock: bool) -> Result<Self, String> {
        let listener = TcpListener::bind(addr)
            .map_err(|e| format!("--foxglove {addr}: cannot listen there: {e}"))?;
        let local = listener
            .local_addr()
            .map_err(|e| format!("--foxglove {addr}: {e}"))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| format!("--foxglove {addr}: {e}"))?;
        let server = Server::new(listener, loaded, wall_clock)?;
        let (tx, rx) = sync_channel(QUEUE_MESSAGES);
        let thread = std::thread::Builder::new()
            .name("foxglove".into())
            .spawn(move || server.run(rx))
            .map_err(|e| format!("--foxglove: cannot start the server thread: {e}"))?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
            addr: local,
            queue_drops: 0,
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Hands one message to the server thread without waiting: dropped (and counted) when its
    /// queue is full.
    pub fn send(&mut self, st: Stamp, msg: Msg) {
        if let Some(tx) = &self.tx {
            match tx.try_send((st, msg)) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.queue_drops += 1
                }
            }
        }
    }

    /// Ends the stream: the server thread sends what it has, closes the connections and stops.
    pub fn finish(mut self) -> Stats {
        self.tx = None;
        let mut stats = match self.thread.take().map(JoinHandle::join) {
            Some(Ok(s)) => s,
            _ => {
                eprintln!("truck-sim: the foxglove server thread panicked");
                Stats::default()
            }
        };
        stats.queue_drops = self.queue_drops;
        stats
    }
}

/// Selects `foxglove.websocket.v1` in the handshake; a client that does not offer it is
/// refused (400).
struct Subprotocol;

impl Callback for Subprotocol {
    fn on_request(self, req: &Request, mut resp: Response) -> Result<Response, ErrorResponse> {
        let offered = req
            .headers()
            .get_all("Sec-WebSocket-Protocol")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .any(|p| p.trim() == SUBPROTOCOL);
        if !offered {
            let mut e = ErrorResponse::new(Some(format!(
                "this server speaks the subprotocol {SUBPROTOCOL} only"
            )));
            *e.status_mut() = StatusCode::BAD_REQUEST;
            return Err(e);
        }
        resp.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            HeaderValue::from_static(SUBPROTOCOL),
        );
        Ok(resp)
    }
}

type Handshake = MidHandshake<ServerHandshake<TcpStream, Subprotocol>>;

/// One connected client.
struct Client {
    ws: WebSocket<TcpStream>,
    peer: SocketAddr,
    /// Its subscription id on each channel.
    subs: [Option<u32>; CHANNEL_COUNT],
    sent: u64,
    drops: u64,
    closed: bool,
}

impl Client {
    /// Queues `msg`; a full write buffer drops it (counted), a broken connection closes the
    /// client.
    fn write(&mut self, msg: Message) -> bool {
        match self.ws.write(msg) {
            Ok(()) => true,
            // Buffered: the socket takes it later.
            Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => true,
            Err(tungstenite::Error::WriteBufferFull(_)) => {
                self.drops += 1;
                false
            }
            Err(_) => {
                self.closed = true;
                false
            }
        }
    }

    /// Queues one message-data frame for subscription `sub`.
    fn message_data(&mut self, sub: u32, log_ns: u64, json: &[u8]) {
        let mut frame = Vec::with_capacity(13 + json.len());
        frame.push(OP_MESSAGE_DATA);
        frame.extend_from_slice(&sub.to_le_bytes());
        frame.extend_from_slice(&log_ns.to_le_bytes());
        frame.extend_from_slice(json);
        if self.write(Message::binary(frame)) {
            self.sent += 1;
        }
    }

    fn status(&mut self, level: u8, message: &str) {
        let text = serde_json::json!({"op": "status", "level": level, "message": message});
        self.write(Message::text(text.to_string()));
    }
}

/// The clients, as the encoder's [`Sink`].
struct Clients {
    list: Vec<Client>,
    /// How many clients subscribe to each channel.
    subscribers: [u32; CHANNEL_COUNT],
    /// The last message of the channels sent only on change.
    latched: [Option<(Stamp, Vec<u8>)>; CHANNEL_COUNT],
    stats: Stats,
}

/// The channels whose last message a new subscriber gets at once.
fn latched(ch: Ch) -> bool {
    matches!(ch, Ch::SceneStatic | Ch::SceneMap | Ch::ScenePath)
}

impl Sink for Clients {
    fn wants(&self, ch: Ch) -> bool {
        latched(ch) || self.subscribers[ch as usize] > 0
    }
    fn put(&mut self, ch: Ch, st: Stamp, json: &[u8]) -> Result<(), String> {
        let i = ch as usize;
        if latched(ch) {
            self.latched[i] = Some((st, json.to_vec()));
        }
        if self.subscribers[i] > 0 {
            for c in self.list.iter_mut().filter(|c| !c.closed) {
                if let Some(sub) = c.subs[i] {
                    c.message_data(sub, st.log, json);
                }
            }
        }
        Ok(())
    }
}

impl Clients {
    /// Acts on one text message of client `k`: `subscribe` and `unsubscribe`; anything else
    /// gets a warning status (this server declares no optional capability).
    fn on_text(&mut self, k: usize, text: &str) {
        let v: serde_json::Value = match serde_json::from_str(text) {
            Ok(v) => v,
            Err(_) => return self.list[k].status(2, "not a JSON message"),
        };
        match v["op"].as_str() {
            Some("subscribe") => {
                let subs = v["subscriptions"].as_array().cloned().unwrap_or_default();
                for s in subs {
                    let (Some(id), Some(ch)) = (s["id"].as_u64(), s["channelId"].as_u64()) else {
                        self.list[k]
                            .status(1, "subscribe: each subscription needs id and channelId");
                        continue;
                    };
                    let (id, ch) = (id as u32, ch as usize);
                    let c = &mut self.list[k];
                    if ch >= CHANNEL_COUNT {
                        c.status(1, &format!("subscribe: no channel {ch}"));
                    } else if c.subs[ch].is_some() {
                        c.status(1, &format!("subscribe: channel {ch} is subscribed already"));
                    } else if c.subs.contains(&Some(id)) {
                        c.status(1, &format!("subscribe: subscription id {id} is in use"));
                    } else {
                        c.subs[ch] = Some(id);
                        self.subscribers[ch] += 1;
                        if let Some((st, json)) = &self.latched[ch] {
                            self.list[k].message_data(id, st.log, json);
                        }
                    }
                }
            }
            Some("unsubscribe") => {
                let ids = v["subscriptionIds"].as_array().cloned().unwrap_or_default();
                for id in ids.iter().filter_map(|x| x.as_u64()) {
                    let c = &mut self.list[k];
                    if let Some(ch) = c.subs.iter().position(|s| *s == Some(id as u32)) {
                        c.subs[ch] = None;
                        self.subscribers[ch] -= 1;
                    }
                }
            }
            Some(op) => {
                let m = format!("{op}: not supported by this server");
                self.list[k].status(1, &m);
            }
            None => self.list[k].status(2, "a message without op"),
        }
    }

    /// Reads what each client sent.
    fn read(&mut self) {
        for k in 0..self.list.len() {
            loop {
                match self.list[k].ws.read() {
                    Ok(Message::Text(t)) => self.on_text(k, t.as_str()),
                    // Pings are answered by tungstenite; a close is answered, then the
                    // connection ends with an error below.
                    Ok(_) => {}
                    Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => break,
                    Err(_) => {
                        self.list[k].closed = true;
                        break;
                    }
                }
            }
        }
    }

    /// Flushes every client's buffer as far as its socket takes it; forgets closed clients.
    fn flush(&mut self) {
        for c in self.list.iter_mut().filter(|c| !c.closed) {
            match c.ws.flush() {
                Ok(()) => {}
                Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => {}
                Err(_) => c.closed = true,
            }
        }
        let mut k = 0;
        while k < self.list.len() {
            if self.list[k].closed {
                let c = self.list.swap_remove(k);
                self.forget(&c);
            } else {
                k += 1;
            }
        }
    }

    fn forget(&mut self, c: &Client) {
        for (ch, s) in c.subs.iter().enumerate() {
            if s.is_some() {
                self.subscribers[ch] -= 1;
            }
        }
        self.stats.sent += c.sent;
        self.stats.client_drops += c.drops;
        if c.drops > 0 {
            eprintln!(
                "truck-sim: foxglove: client {} read too slowly: {} messages dropped for it",
                c.peer, c.drops
            );
        }
    }
}

/// The server thread's state.
struct Server {
    listener: TcpListener,
    loaded: Loaded,
    wall_clock: bool,
    encoder: Encoder,
    /// `serverInfo` and `advertise`, as sent to every new client.
    hello: [String; 2],
    pending: Vec<(Instant, Handshake)>,
    clients: Clients,
    static_sent: bool,
}

impl Server {
    fn new(listener: TcpListener, loaded: &Loaded, wall_clock: bool) -> Result<Self, String> {
        let channels = mcap_out::channels()?;
        let advertise = serde_json::json!({
            "op": "advertise",
            "channels": channels.iter().enumerate().map(|(id, c)| serde_json::json!({
                "id": id,
                "topic": c.topic,
                "encoding": "json",
                "schemaName": c.schema_name,
                "schema": String::from_utf8_lossy(&c.schema),
                "schemaEncoding": "jsonschema",
            })).collect::<Vec<_>>(),
        });
        let s = &loaded.scenario;
        let session = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let info = serde_json::json!({
            "op": "serverInfo",
            "name": format!("truck-sim {}", s.name),
            "capabilities": [],
            "metadata": {
                "scenario": s.name,
                "seed": s.seed.to_string(),
                "controller": loaded.params.controller.kind.as_str(),
                "log_time": if wall_clock {
                    "wall clock (CLOCK_REALTIME) at the recorder's receipt"
                } else {
                    "sim time since the start of the run (lockstep)"
                },
            },
            "sessionId": session.to_string(),
        });
        Ok(Self {
            listener,
            loaded: loaded.clone(),
            wall_clock,
            encoder: Encoder::new(loaded),
            hello: [info.to_string(), advertise.to_string()],
            pending: Vec::new(),
            clients: Clients {
                list: Vec::new(),
                subscribers: [0; CHANNEL_COUNT],
                latched: Default::default(),
                stats: Stats::default(),
            },
            static_sent: false,
        })
    }

    fn config() -> WebSocketConfig {
        WebSocketConfig::default().max_write_buffer_size(CLIENT_BUFFER_BYTES)
    }

    /// Takes new connections and moves handshakes on.
    fn accept(&mut self) {
        loop {
            match self.listener.accept() {
                Ok((stream, _)) => {
                    let ok =
                        stream.set_nonblocking(true).is_ok() && stream.set_nodelay(true).is_ok();
                    if ok {
                        let r = tungstenite::accept_hdr_with_config(
                            stream,
                            Subprotocol,
                            Some(Self::config()),
                        );
                        self.handshake(Instant::now(), r);
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(_) => break,
            }
        }
        let now = Instant::now();
        for (t0, mid) in std::mem::take(&mut self.pending) {
            if now.duration_since(t0) < HANDSHAKE_TIMEOUT {
                self.handshake(t0, mid.handshake());
            }
        }
    }

    fn handshake(
        &mut self,
        t0: Instant,
        r: Result<WebSocket<TcpStream>, HandshakeError<ServerHandshake<TcpStream, Subprotocol>>>,
    ) {
        match r {
            Ok(ws) => {
                let Ok(peer) = ws.get_ref().peer_addr() else {
                    return;
                };
                let mut c = Client {
                    ws,
                    peer,
                    subs: [None; CHANNEL_COUNT],
                    sent: 0,
                    drops: 0,
                    closed: false,
                };
                for text in &self.hello {
                    c.write(Message::text(text.clone()));
                }
                self.clients.stats.clients += 1;
                self.clients.list.push(c);
            }
            Err(HandshakeError::Interrupted(mid)) => self.pending.push((t0, mid)),
            // Not a WebSocket, or not ours: the connection is dropped.
            Err(HandshakeError::Failure(_)) => {}
        }
    }

    /// Encodes one drained message for the clients.
    fn encode(&mut self, st: Stamp, msg: Msg) -> Result<(), String> {
        let (enc, sink) = (&mut self.encoder, &mut self.clients);
        if !self.static_sent {
            self.static_sent = true;
            let first = Stamp {
                log: st.log,
                publish: st.log,
            };
            enc.static_scene(&self.loaded, first, sink)?;
        }
        match msg {
            Msg::Sensors(f) => enc.sensors(&f, st, sink),
            Msg::Actuation(a, frames) => {
                enc.actuation(&a, st, sink)?;
                // As `run.mcap` reads them from can.log: stamped to the microsecond.
                let t = st.publish / 1_000 * 1_000;
                let can = Stamp {
                    log: if self.wall_clock { st.log } else { t },
                    publish: t,
                };
                frames.iter().try_for_each(|f| enc.can_frame(f, can, sink))
            }
            Msg::PlanRequest(r) => enc.plan_request(&r, st, sink),
            Msg::Path(p) => enc.path(&p, st, sink),
            Msg::ControllerState(s) => enc.controller_state(&s, st, sink),
            Msg::Truth(t) => enc.truth(&t, st, sink),
            Msg::ControllerTiming(t) => enc.controller_timing(&t, st, sink),
            Msg::PlannerTiming(t) => enc.planner_timing(&t, st, sink),
            Msg::PlantTiming(t) => enc.plant_timing(&t, st, sink),
        }
    }

    /// Serves until the recorder hangs up, then closes every connection.
    fn run(mut self, rx: Receiver<(Stamp, Msg)>) -> Stats {
        let mut failed = false;
        let mut done = false;
        while !done {
            self.accept();
            self.clients.read();
            let mut batch = 0;
            let mut next = rx.recv_timeout(POLL);
            loop {
                match next {
                    Ok((st, msg)) => {
                        if let Err(e) = self.encode(st, msg) {
                            if !failed {
                                eprintln!("truck-sim: foxglove: {e}");
                                failed = true;
                            }
                        }
                    }
                    Err(RecvTimeoutError::Timeout) => break,
                    Err(RecvTimeoutError::Disconnected) => {
                        done = true;
                        break;
                    }
                }
                batch += 1;
                if batch == BATCH {
                    break;
                }
                next = rx.try_recv().map_err(|e| match e {
                    std::sync::mpsc::TryRecvError::Empty => RecvTimeoutError::Timeout,
                    std::sync::mpsc::TryRecvError::Disconnected => RecvTimeoutError::Disconnected,
                });
            }
            self.clients.flush();
        }
        // The run is over: what is buffered goes out, then a close frame.
        for c in &mut self.clients.list {
            let _ = c.ws.close(None);
        }
        let t0 = Instant::now();
        while !self.clients.list.is_empty() && t0.elapsed() < CLOSE_TIMEOUT {
            self.clients.read();
            self.clients.flush();
            std::thread::sleep(Duration::from_millis(2));
        }
        for c in std::mem::take(&mut self.clients.list) {
            self.clients.forget(&c);
        }
        self.clients.stats
    }
}
