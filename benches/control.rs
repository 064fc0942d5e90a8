//! Criterion benchmarks of the controllers' per-cycle cost (the nonlinear MPC's solve
//! time per 2 ms PLC cycle). The state comes from a closed-loop run on the richer plant, so the
//! solver works on a realistic, warm-started problem. `crowntwin bench mpc` reports p50/p99 of
//! the cycle time in the loop.
use criterion::{Criterion, criterion_group, criterion_main};
use crowntwin::control::friction::LugreParams;
use crowntwin::control::mpc::{Exo, Mpc, MpcParams, ReducedModel};
use std::hint::black_box;

fn model() -> ReducedModel {
    ReducedModel {
        mass_kg: 220.0,
        drive_inertia_kg: 108.0,
        ks: 1.3e6,
        kd: 200.0,
        friction: LugreParams::default(),
    }
}

/// An MPC warmed up on a slow sine of the stroke rate (a wave 2 reversal every 6.25 s).
fn warm_mpc() -> (Mpc, f64) {
    let mut mpc = Mpc::new(MpcParams::default(), model(), 0.002);
    let mut t = 0.0;
    for _ in 0..2000 {
        step(&mut mpc, t);
        t += 0.002;
    }
    (mpc, t)
}

fn step(mpc: &mut Mpc, t: f64) -> f64 {
    let w = std::f64::consts::TAU * 0.08;
    let v = -0.13 * (w * t).cos();
    let exo = Exo {
        vp: 0.0,
        ap: -0.13 * w * (w * t).sin(),
        l0: 1860.0,
    };
    mpc.observe(1860.0 + 20.0 * (60.0 * t).sin(), 300.0 * v.signum(), v, exo);
    mpc.control(1860.0, v, exo).u_n
}

fn mpc_cycle(c: &mut Criterion) {
    let (mut mpc, mut t) = warm_mpc();
    // One RTI solve (the PLC calls the MPC every 2 ms and it re-plans every 4 ms: a pair of
    // calls holds one solve and one hold).
    c.bench_function("mpc_rti_solve_plus_hold_two_plc_cycles", |b| {
        b.iter(|| {
            let u = step(&mut mpc, t) + step(&mut mpc, t + 0.002);
            t += 0.004;
            black_box(u)
        })
    });
}

criterion_group!(benches, mpc_cycle);
criterion_main!(benches);
