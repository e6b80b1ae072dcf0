//! Live SocketCAN test (issue 6): sends a tick's frames on `vcan0` and reads them back on a
//! second socket. Runs where the interface exists (`ip link add dev vcan0 type vcan && ip link
//! set up vcan0`); elsewhere it prints why it is skipped and passes.

use ipc_types::can::CommandDecoder;
use ipc_types::{Actuation, ActuationMode};
use plant_sim::can_io::{interface_exists, CanOutput, SocketCanBus};
use std::time::Duration;

const IFACE: &str = "vcan0";

#[test]
fn frames_sent_on_vcan0_are_received_and_decode() {
    if !interface_exists(IFACE) {
        eprintln!(
            "skipping: no {IFACE} (/sys/class/net/{IFACE} is absent; this kernel has no CAN \
             support or the interface was not created)"
        );
        return;
    }
    let rx = SocketCanBus::open(IFACE).expect("open vcan0 for reading");
    let log = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("live_can.log");
    let mut out = CanOutput::new(Some(IFACE), Some(&log)).expect("open vcan0 for writing");
    let mut dec = CommandDecoder::new();
    for k in 0..50u64 {
        let a = Actuation {
            vref_mps: k as f64 * 0.1,
            brake_demand_mps2: 0.5,
            curvature_demand_1pm: -0.05,
            mode: ActuationMode::Normal,
            ..Actuation::default()
        };
        let (sent, _) = out.send(k * 20_000_000, &a).unwrap();
        let mut cmd = None;
        for s in &sent {
            let got = rx
                .recv_timeout(Duration::from_secs(2))
                .unwrap()
                .expect("frame arrives within 2 s");
            assert_eq!(&got, s);
            cmd = dec.decode(&got).unwrap().command;
        }
        let cmd = cmd.expect("complete command");
        assert!((cmd.vref_mps - a.vref_mps).abs() < 1e-3);
    }
    assert_eq!(out.stats().socket_errors, 0);
}
