//! Bridge benchmarks: the datagram codec (criterion) and the live paths on loopback.
//!
//! `cargo bench --bench bridge_udp` runs the codec micro-benchmarks, then the UDP path at
//! 500 Hz and the OPC UA path at its subscription rate for `CROWNTWIN_BENCH_SECS` seconds
//! (default 10; docs/performance.md's figure uses 600), printing loss and latency p50/p99.
//! `CROWNTWIN_BENCH_ONLY=udp` or `=opcua` runs one path; `CROWNTWIN_BENCH_OPCUA_RATES=50,500`
//! sets the OPC UA rates [Hz].

use std::hint::black_box;
use std::time::Duration;

use criterion::Criterion;
use crowntwin::bridge::bench::{bench_udp, synthetic_frame};
use crowntwin::bridge::datagram::{Datagram, decode, encode};

fn codec(c: &mut Criterion) {
    let d = Datagram {
        session: 1,
        seq: 2,
        sent_unix_ns: 3,
        frame: synthetic_frame(7, 500.0),
    };
    let b = encode(&d);
    c.bench_function("datagram_encode", |bn| bn.iter(|| encode(black_box(&d))));
    c.bench_function("datagram_decode", |bn| bn.iter(|| decode(black_box(&b))));
}

fn main() {
    let mut c = Criterion::default()
        .configure_from_args()
        .measurement_time(Duration::from_secs(2));
    codec(&mut c);
    c.final_summary();

    let secs: f64 = std::env::var("CROWNTWIN_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    // CROWNTWIN_BENCH_ONLY=udp or =opcua runs one path.
    let only = std::env::var("CROWNTWIN_BENCH_ONLY").unwrap_or_default();
    if only.is_empty() || only == "udp" {
        match bench_udp(500.0, Duration::from_secs_f64(secs)) {
            Ok(r) => println!("{r}"),
            Err(e) => eprintln!("udp bench failed: {e}"),
        }
    }
    #[cfg(feature = "bridge")]
    if only.is_empty() || only == "opcua" {
        let dir = std::env::temp_dir().join(format!("crowntwin-bench-pki-{}", std::process::id()));
        // OPC UA at its subscription rate (50 Hz sampling, 20 ms publishing), then the 500 Hz stream.
        // CROWNTWIN_BENCH_OPCUA_RATES=50,500 (default) chooses the offered rates [Hz].
        let rates: Vec<f64> = std::env::var("CROWNTWIN_BENCH_OPCUA_RATES")
            .unwrap_or_else(|_| "50,500".into())
            .split(',')
            .filter_map(|r| r.trim().parse().ok())
            .collect();
        let runs = rates.iter().flat_map(|&r| [(r, true), (r, false)]);
        for (rate, atomic) in runs {
            match crowntwin::bridge::bench::bench_opcua(rate, Duration::from_secs_f64(secs), 20, atomic, &dir) {
                Ok(r) => println!("{r}"),
                Err(e) => eprintln!("opc ua bench failed: {e}"),
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
