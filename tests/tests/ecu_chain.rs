//! The CAN actuation chain the plant runs with `--actuation can`, end to end in one process:
//! the controller's tick → the real encoder → frames → the plant's ECU model → the plant.
//! Dropping every frame for three periods brings the truck to a controlled stop; a corrupted
//! checksum is rejected and counted and changes nothing.
use controller::baseline::straight_path;
use controller::tick::{ControllerCore, TickOutput};
use ipc_types::can::{CanFrame, CommandEncoder, FRAMES_PER_COMMAND};
use ipc_types::{Header, PathMsg, SensorFrame};
use plant_sim::ecu::Ecu;
use plant_sim::Plant;

/// Runs the straight scenario through the CAN chain; `tamper(tick, frames)` may drop (return
/// false) or alter the frames of a tick. Returns the true speeds per tick and the ECU.
fn drive(
    ticks: u64,
    mut tamper: impl FnMut(u64, &mut [CanFrame; FRAMES_PER_COMMAND]) -> bool,
) -> (Vec<f64>, Ecu, u32) {
    let loaded = config::load_scenario(&tests::scenario("straight")).unwrap();
    let mut plant = Plant::new(&loaded.scenario, &loaded.params).unwrap();
    let mut core = ControllerCore::new(&loaded, true).unwrap();
    let mut enc = CommandEncoder::new();
    let mut ecu = Ecu::new(plant.period_ns());
    let mut frame = SensorFrame::default();
    let mut out: Box<TickOutput> = Box::default();
    let mut ans: Box<PathMsg> = Box::default();
    let mut speeds = Vec::new();
    plant.initial_frame(&mut frame);
    for k in 0..ticks {
        core.step(&frame, &mut out);
        if out.request_ready {
            let r = &out.request;
            straight_path(&r.ego.pose, &r.goal, 6.0, 0.5, &mut ans);
            ans.request_id = r.request_id;
            ans.effective_tick = r.effective_tick;
            core.on_path(&ans);
        }
        let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
        enc.encode(&out.actuation, &mut frames);
        let t = plant.sim_time_ns();
        if tamper(k, &mut frames) {
            for f in &frames {
                let _ = ecu.on_frame(t, f);
            }
        }
        let cmd = ecu.command(t).map(|c| c.to_actuation(Header::default(), k));
        plant.advance(cmd.as_ref(), &mut frame);
        speeds.push(plant.state().v);
    }
    let mut truth = Box::<ipc_types::Truth>::default();
    plant.fill_truth(&mut truth);
    (speeds, ecu, truth.stale_commands)
}

#[test]
fn three_silent_periods_stop_the_truck() {
    // Silence from tick 400 (the truck cruises at about 6 m/s by then) to the end.
    let (v, ecu, stale) = drive(900, |k, _| k < 400);
    assert!(v[399] > 4.0, "not cruising before the drop: {}", v[399]);
    assert_eq!(ecu.timeouts(), 1);
    assert!(stale > 0);
    assert!(
        v[899].abs() < 0.05,
        "still moving after the drop: {}",
        v[899]
    );
    // Two silent periods are tolerated: the truck keeps cruising.
    let (v2, ecu2, stale2) = drive(500, |k, _| !(400..402).contains(&k));
    assert_eq!(ecu2.timeouts(), 0);
    assert_eq!(stale2, 0);
    assert!(v2[499] > 4.0);
}

#[test]
fn corrupted_checksum_is_rejected_and_counted() {
    let clean = drive(500, |_, _| true);
    let (v, ecu, stale) = drive(500, |k, f| {
        if k % 50 == 25 {
            f[0].data[7] ^= 0x10; // flips a bit of the XBR checksum nibble
        }
        true
    });
    assert_eq!(ecu.errors().total(), 10, "{:?}", ecu.errors());
    assert_eq!(stale, 0, "one bad frame must not stop the truck");
    // The last valid command holds for the tick whose frame was rejected, so the runs stay close.
    let dv = v
        .iter()
        .zip(&clean.0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(dv < 0.5, "{dv}");
}
