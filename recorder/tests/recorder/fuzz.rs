//! The reading path under 100,000 random and mutated inputs (deterministic: a fixed seed): it
//! returns a recording or an error naming the file, and never panics, aborts or hangs. The
//! inputs are valid recordings with bits flipped, bytes and declared lengths overwritten,
//! ranges cut, repeated and replaced, truncations, and random bytes with and without the MCAP
//! magic.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use protocol::{encode, ArmCommand, Header, Keys};
use recorder::read_recording;

use crate::rng::Rng;

fn header(k: u64) -> Header {
    crate::common::header_at(k, 0, "fuzz", 7)
}

/// A valid recording of `n` steps: commands, states (with their frames), a raw payload.
fn seed(n: u64, chunk_interval_ns: u64) -> Vec<u8> {
    let keys = Keys::new("fuzz").unwrap();
    let mut rec = crate::common::in_memory(
        &[("configuration", "[timing]\ndt_secs = 0.05\n")],
        chunk_interval_ns,
    );
    for k in 0..n {
        let t = k * 50_000_000;
        let cmd = ArmCommand {
            header: header(k),
            qdot_rad_s: [k as f64 * 0.01; 6],
        };
        rec.record(&keys.arm_command(), &encode(&cmd), t).unwrap();
        let state = crate::common::state(header(k), k);
        rec.record(&keys.vehicle_state(), &encode(&state), t + 1)
            .unwrap();
        if k % 7 == 3 {
            rec.record(&keys.arm_command(), b"{not json", t + 2)
                .unwrap();
        }
    }
    rec.finish().unwrap().1.into_inner()
}

const LENGTHS: [u64; 8] = [0, 1, 9, 0xFF, 0xFFFF_FFFF, 1 << 40, u64::MAX, u64::MAX / 2];
const BYTES: [u8; 6] = [0x00, 0x01, 0x7F, 0x80, 0xFE, 0xFF];

fn mutate(rng: &mut Rng, input: &mut Vec<u8>) {
    let len = input.len();
    match rng.below(8) {
        0 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(len);
                input[i] ^= 1 << rng.below(8);
            }
        }
        1 => {
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(len);
                input[i] = BYTES[rng.below(BYTES.len())];
            }
        }
        2 if len >= 8 => {
            // A declared length (or count, or size) somewhere: a u64 or u32 overwritten.
            let v = LENGTHS[rng.below(LENGTHS.len())];
            let i = rng.below(len.saturating_sub(8));
            if rng.below(2) == 0 {
                input[i..i + 8].copy_from_slice(&v.to_le_bytes());
            } else {
                input[i..i + 4].copy_from_slice(&(v as u32).to_le_bytes());
            }
        }
        3 => input.truncate(rng.below(len)),
        4 => {
            let a = rng.below(len);
            let b = (a + 1 + rng.below(64)).min(len);
            input.drain(a..b);
        }
        5 => {
            let a = rng.below(len);
            let b = (a + 1 + rng.below(256)).min(len);
            let piece: Vec<u8> = input[a..b].to_vec();
            let at = rng.below(input.len());
            input.splice(at..at, piece);
        }
        6 => {
            let a = rng.below(len);
            let b = (a + 1 + rng.below(32)).min(len);
            for x in &mut input[a..b] {
                *x = rng.next() as u8;
            }
        }
        2 => input.push(rng.next() as u8),
        _ => {
            // An opcode byte somewhere else: records that are not where they should be.
            let i = rng.below(len);
            input[i] = rng.below(0x12) as u8;
        }
    }
    if input.is_empty() {
        input.push(0);
    }
}

#[test]
fn a_hundred_thousand_random_and_mutated_inputs_never_panic() {
    let seeds = [
        seed(1, 1),
        seed(12, 200_000_000),
        seed(40, 1_000_000_000),
        seed(40, 1),
    ];
    for s in &seeds {
        assert!(read_recording("seed.mcap", s).unwrap().complete);
    }
    let mut rng = Rng(0x005e_ed0f_a0b5_u64);
    let (mut ok, mut err) = (0u32, 0u32);
    const INPUTS: u32 = 100_000;
    for i in 0..INPUTS {
        let input: Vec<u8> = match i % 10 {
            // Random bytes, with the magic (so that the records are parsed) and without.
            0 => {
                let mut v = b"\x89MCAP0\r\n".to_vec();
                v.extend((0..rng.below(600)).map(|_| rng.next() as u8));
                v
            }
            1 => (0..rng.below(64)).map(|_| rng.next() as u8).collect(),
            _ => {
                let mut v = seeds[rng.below(seeds.len())].clone();
                for _ in 0..1 + rng.below(3) {
                    mutate(&mut rng, &mut v);
                }
                v
            }
        };
        let result = std::panic::catch_unwind(|| read_recording("fuzz.mcap", &input));
        match result {
            Ok(Ok(r)) => {
                ok += 1;
                // Whatever is read fits in what was given.
                let payload: usize = r.messages.iter().map(|m| m.data.len()).sum();
                assert!(
                    payload <= 64 * input.len() + 4096,
                    "input {i}: {payload} bytes"
                );
            }
            Ok(Err(e)) => {
                err += 1;
                assert!(e.to_string().contains("fuzz.mcap"), "input {i}: {e}");
            }
            Err(_) => {
                let path = std::env::temp_dir().join(format!("auvms-fuzz-{i}.mcap"));
                let _ = std::fs::write(&path, &input);
                panic!("input {i} panicked through the reading boundary (saved to {path:?})");
            }
        }
    }
    println!("{INPUTS} inputs: {ok} read, {err} refused");
    assert_eq!(ok + err, INPUTS);
    assert!(
        ok > 1_000 && err > 1_000,
        "both outcomes exercised: {ok} / {err}"
    );
}
