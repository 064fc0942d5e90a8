//! Criterion benchmark of the reduced plant: 10 s of wave 3 at 6 bar with the thesis model.
use criterion::{Criterion, criterion_group, criterion_main};
use crowntwin::sim::model::Model;
use crowntwin::sim::waves::Wave;

fn plant(c: &mut Criterion) {
    let model = Model::parse(crowntwin::scene::THESIS_MODEL, "thesis").expect("embedded model parses");
    c.bench_function("plant_wave3_10s_thesis", |b| {
        b.iter(|| crowntwin::headless::bench_plant(&model, &Wave::Wave3, 6.0, 10.0, 1e-3))
    });
}

criterion_group!(benches, plant);
criterion_main!(benches);
