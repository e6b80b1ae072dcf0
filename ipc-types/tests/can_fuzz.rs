//! Property test of the decoder (issue 6, acceptance "fuzz"): 10^5 random frames per case give
//! typed errors and never a panic, and whatever the decoder accepts really is a well-formed
//! command frame. Seeded, so a failure reproduces.

use ipc_types::can::*;
use ipc_types::ActuationMode;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

const N: usize = 100_000;

/// True when `f` is one of our three messages (any priority), 8 bytes, checksum right.
fn well_formed(f: &CanFrame) -> bool {
    if !f.is_extended() || f.flags & !CAN_FLAG_EXTENDED != 0 || f.len != 8 || f.id > CAN_EFF_MASK {
        return false;
    }
    let j = J1939Id::from_raw(f.id);
    let ours = [XBR_ID, VREF_ID, CURVATURE_ID]
        .iter()
        .any(|id| (id & 0x03FF_FFFF) == (f.id & 0x03FF_FFFF));
    if !ours {
        return false;
    }
    match j.pgn {
        PGN_XBR => {
            xbr_checksum(f.id, &f.data, SIG_XBR_COUNTER.get(&f.data) as u8)
                == SIG_XBR_CHECKSUM.get(&f.data) as u8
        }
        _ => command_crc(f.id, &f.data) == f.data[7],
    }
}

fn random_frame(rng: &mut Rng) -> CanFrame {
    let mut f = CanFrame {
        id: match rng.below(4) {
            0 => rng.next() as u32,
            1 => rng.next() as u32 & CAN_EFF_MASK,
            // One of our PGNs with random priority / source / destination.
            2 => {
                let base = [XBR_ID, VREF_ID, CURVATURE_ID][rng.below(3) as usize];
                base ^ (rng.next() as u32
                    & 0x1C00_FFFF
                    & if rng.below(2) == 0 {
                        0x1C00_0000
                    } else {
                        0x1C00_FFFF
                    })
            }
            _ => [XBR_ID, VREF_ID, CURVATURE_ID][rng.below(3) as usize],
        },
        len: if rng.below(4) == 0 {
            rng.next() as u8
        } else {
            8
        },
        flags: if rng.below(8) == 0 {
            rng.next() as u8
        } else {
            CAN_FLAG_EXTENDED
        },
        reserved: [0; 2],
        data: rng.next().to_le_bytes(),
    };
    if rng.below(16) == 0 {
        f.reserved = [rng.next() as u8, 0];
    }
    f
}

#[test]
fn random_frames_give_errors_never_a_panic() {
    let mut rng = Rng(0xF022_2026);
    let mut dec = CommandDecoder::new();
    let mut accepted = 0usize;
    for _ in 0..N {
        let f = random_frame(&mut rng);
        match dec.decode(&f) {
            Ok(d) => {
                accepted += 1;
                assert!(well_formed(&f), "accepted a malformed frame {f:?}");
                if let Some(c) = d.command {
                    assert!(c.vref_mps.is_finite() && c.brake_demand_mps2 >= 0.0);
                    assert!(c.curvature_demand_1pm.is_finite());
                }
            }
            Err(e) => {
                // Every error renders (Display must not panic either).
                let _ = format!("{e}");
            }
        }
    }
    assert_eq!(dec.errors().total() as usize, N - accepted);
    // Random payloads pass a CRC-8 about 1 in 256 times and XBR's 4-bit checksum 1 in 16; the
    // counter and signal checks reject most of those too.
    assert!(accepted < N / 50, "accepted {accepted} random frames");
}

#[test]
fn random_bytes_on_valid_identifiers_are_rejected_by_the_crc() {
    let mut rng = Rng(42);
    let mut dec = CommandDecoder::new();
    let mut crc_pass = 0usize;
    for _ in 0..N {
        let id = [VREF_ID, CURVATURE_ID][rng.below(2) as usize];
        let f = CanFrame::extended(id, &rng.next().to_le_bytes()).unwrap();
        let r = dec.decode(&f);
        if !matches!(r, Err(DecodeError::BadChecksum { .. })) {
            crc_pass += 1;
            assert_eq!(command_crc(f.id, &f.data), f.data[7]);
        }
    }
    // Expected N/256 ≈ 390; allow a wide band.
    assert!(
        crc_pass > 200 && crc_pass < 700,
        "{crc_pass} random frames passed the CRC"
    );
}

#[test]
fn every_single_bit_error_in_a_proprietary_frame_is_caught() {
    let mut enc = CommandEncoder::new();
    let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
    let mut rng = Rng(3);
    for _ in 0..500 {
        enc.encode_values(
            (rng.below(20_000) as f64) / 1000.0,
            (rng.below(6_000) as f64) / 1000.0,
            (rng.below(3400) as f64) / 10_000.0 - 0.17,
            ActuationMode::Normal,
            &mut frames,
        );
        for f in &frames[1..] {
            for bit in 0..64 {
                let mut bad = *f;
                bad.data[bit / 8] ^= 1 << (bit % 8);
                let mut dec = CommandDecoder::new();
                assert!(
                    matches!(dec.decode(&bad), Err(DecodeError::BadChecksum { .. })),
                    "bit {bit} of {f:?}"
                );
            }
            // Same for a bit error in the identifier that keeps it one of ours' PGN-wise:
            // the priority bits (the CRC covers the identifier).
            let mut bad = *f;
            bad.id ^= 1 << 27;
            let mut dec = CommandDecoder::new();
            assert!(matches!(
                dec.decode(&bad),
                Err(DecodeError::BadChecksum { .. })
            ));
        }
    }
}
