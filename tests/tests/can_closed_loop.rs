//! Issue 6 in closed loop: the candump log of a run parses back (through the socketcan crate's
//! reader) into exactly the commands the controller sent, in order, none missing; and the plant
//! can drive from the CAN frames through its ECU model.
use ipc_types::can::quantised_command;
use ipc_types::Actuation;
use plant_sim::can_io::parse_candump_commands;
use std::time::Duration;
use tests::*;

#[test]
fn can_log_holds_exactly_the_commands_sent() {
    let out = out_dir("can-log");
    let o = truck_sim(
        &[
            "run",
            scenario("one_obstacle").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(300),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sent: Vec<Actuation> = read_log(&out.join("log/actuation.bin"));
    let logged = parse_candump_commands(&out.join("can.log")).expect("can.log parses");
    assert!(!sent.is_empty());
    assert_eq!(
        logged.len(),
        sent.len(),
        "commands in can.log vs commands sent"
    );
    for (i, (a, l)) in sent.iter().zip(&logged).enumerate() {
        assert_eq!(l.t_ns, a.header.sim_time_ns, "command {i}: timestamp");
        assert_eq!(
            l.command,
            quantised_command(a, (i % 16) as u8),
            "command {i}"
        );
    }
    assert_eq!(
        report(&out)["can"]["frames"].as_u64().unwrap(),
        3 * sent.len() as u64
    );
}

#[test]
fn plant_drives_from_can_frames() {
    let out = out_dir("can-actuation");
    let o = truck_sim(
        &[
            "run",
            scenario("straight").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--actuation",
            "can",
        ],
        Duration::from_secs(300),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = report(&out);
    assert_eq!(r["outcome"], "goal_reached", "{r}");
    assert_eq!(r["stale_commands"], 0, "{r}");
}
