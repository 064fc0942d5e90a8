//! Criterion benchmark of the reduced plant: 10 s of wave 3 at 6 bar with the thesis model, by
//! the first-order scheme at 1 ms (wave evaluated) and the second-order one at 2 ms (wave
//! sampled, `sim::waves::WaveSampler`; `crowntwin bench plant`
//! reports the same pair as real-time factors with their accuracy).
use criterion::{Criterion, criterion_group, criterion_main};
use crowntwin::sim::bench::{bench_setup, time_plant};
use crowntwin::sim::model::Model;
use crowntwin::sim::plant::Scheme;
use crowntwin::sim::waves::Wave;

fn plant(c: &mut Criterion) {
    let model = Model::parse(crowntwin::scene::THESIS_MODEL, "thesis").expect("embedded model parses");
    let setup = bench_setup(6.0);
    for (name, scheme, h, sampled) in [
        ("plant_wave3_10s_thesis_euler_1ms", Scheme::Euler, 1e-3, false),
        ("plant_wave3_10s_thesis_trapezoid_2ms", Scheme::Trapezoid, 2e-3, true),
    ] {
        c.bench_function(name, |b| {
            b.iter(|| time_plant(&model, &setup, &Wave::Wave3, 10.0, h, scheme, sampled))
        });
    }
}

criterion_group!(benches, plant);
criterion_main!(benches);
