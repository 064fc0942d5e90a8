//! Deterministic randomized fuzzing of the datagram decoder, the tag-map parser, the node-id
//! parser and the rig-log reader: random and mutated inputs, no panic, and every accepted
//! input is self-consistent. (`fuzz/` holds the coverage-guided cargo-fuzz targets.)

mod bridge_common;

use crowntwin::bridge::FrameSource;
use crowntwin::bridge::bench::synthetic_frame;
use crowntwin::bridge::datagram::{self, DATAGRAM_LEN, Datagram};
use crowntwin::bridge::record::decode_frame_json;
use crowntwin::bridge::replay::CsvSource;
use crowntwin::bridge::tagmap::{NodeRef, TagMap};

/// splitmix64: a tiny deterministic generator, no dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

fn mutate(rng: &mut Rng, mut b: Vec<u8>) -> Vec<u8> {
    for _ in 0..=rng.below(4) {
        match rng.below(5) {
            0 if !b.is_empty() => {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
            1 if !b.is_empty() => {
                let i = rng.below(b.len());
                b[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(b.len() + 1);
                b.insert(i, rng.next() as u8);
            }
            3 if !b.is_empty() => {
                let i = rng.below(b.len());
                b.remove(i);
            }
            _ => {
                let n = rng.below(b.len() + 1);
                b.truncate(n);
            }
        }
    }
    b
}

#[test]
fn datagram_decoder_never_panics_and_rejects_corruption() {
    let mut rng = Rng(0xC0FFEE);
    let mut accepted = 0;
    for i in 0..200_000u64 {
        let len = match rng.below(4) {
            0 => DATAGRAM_LEN,
            1 => rng.below(300),
            _ => DATAGRAM_LEN + rng.below(3) - 1,
        };
        let b = rng.bytes(len);
        if datagram::decode(&b).is_ok() {
            accepted += 1;
        }
        // Mutations of a valid datagram: rejected unless identical to a valid encoding.
        let d = Datagram {
            session: rng.next() as u32,
            seq: i,
            sent_unix_ns: rng.next() as i64,
            frame: synthetic_frame(i, 500.0),
        };
        let good = datagram::encode(&d).to_vec();
        let m = mutate(&mut rng, good.clone());
        // Rejected unless the mutation re-created valid bytes; then it re-encodes identically.
        if let Ok(back) = datagram::decode(&m) {
            assert_eq!(datagram::encode(&back).to_vec(), m);
        }
        assert_eq!(datagram::decode(&good).ok(), Some(d));
    }
    // Random bytes pass the magic, version and CRC-32 checks with odds ~2^-72.
    assert_eq!(accepted, 0);
}

const SEED_MAP: &str = r#"
[time]
node = "ns=2;s=Rig.t_s"
[mode]
node = "ns=2;i=17"
write_node = "ns=2;s=Rig.mode_cmd"
[alarms]
node = "ns=2;g=09087e75-8e5e-499b-954f-f2a9603db28a"
[channels.wt002_hook_N]
node = "ns=2;s=Rig.WT002"
unit = "kN"
scale = 1.5
offset = -0.25
[channels.pt001_air_bar]
node = "ns=3;b=M/RbKBsRVkePCePcx24oRA=="
unit = "kPa"
"#;

#[test]
fn tagmap_parser_never_panics() {
    let seed = TagMap::parse(SEED_MAP, "seed").expect("seed map is valid");
    assert_eq!(seed.channels.len(), 2);
    let mut rng = Rng(42);
    let alphabet: Vec<char> = "[]=\"'.;,#\n ns=i;s=g-b_0123456789abcdefxyzNkPa\\{}:+-eE"
        .chars()
        .collect();
    let mut ok = 0;
    for _ in 0..30_000 {
        // Mutated seed (bytes, then lossy UTF-8).
        let m = mutate(&mut rng, SEED_MAP.as_bytes().to_vec());
        let text = String::from_utf8_lossy(&m);
        if let Ok(map) = TagMap::parse(&text, "fuzz") {
            ok += 1;
            for c in &map.channels {
                assert!(c.scale.is_finite() && c.scale != 0.0 && c.factor.is_finite());
            }
        }
        // Random strings from a TOML-ish alphabet.
        let n = rng.below(200);
        let s: String = (0..n).map(|_| alphabet[rng.below(alphabet.len())]).collect();
        let _ = TagMap::parse(&s, "fuzz");
        let _ = NodeRef::parse(&s);
        // Node ids: whatever parses prints back to something that parses to the same.
        if let Ok(nr) = NodeRef::parse(&s) {
            assert_eq!(NodeRef::parse(&nr.to_string()), Ok(nr));
        }
    }
    assert!(ok > 0, "no mutation survived; the fuzzer is not exploring valid maps");
}

#[test]
fn frame_json_decoder_never_panics() {
    let mut rng = Rng(7);
    let good = crowntwin::bridge::record::encode_frame_json(&synthetic_frame(3, 500.0));
    for _ in 0..50_000 {
        let m = mutate(&mut rng, good.clone());
        let _ = decode_frame_json(&m);
    }
}

#[test]
fn csv_reader_never_panics_on_mangled_logs() {
    let dir = bridge_common::tmp();
    let text = std::fs::read_to_string(bridge_common::rig_log()).expect("rig log");
    let head: String = text.lines().take(60).collect::<Vec<_>>().join("\n");
    let mut rng = Rng(99);
    for i in 0..300 {
        let m = mutate(&mut rng, head.as_bytes().to_vec());
        let m = mutate(&mut rng, m);
        let p = dir.path().join(format!("m{i}.csv"));
        std::fs::write(&p, &m).expect("write");
        if let Ok(mut src) = CsvSource::open(&p) {
            while let Ok(Some(_)) = src.next() {}
        }
    }
}
