//! One control step of the default (fast) simulator: free hand and holding.

use criterion::{criterion_group, criterion_main, Criterion};
use dgrasp::rng::Xorshift;
use dgrasp::sim::config::SimConfig;
use dgrasp::sim::hand_model::HandModel;
use dgrasp::sim::world::HandWorld;
use dgrasp::testbed::throughput::{prepare, run_steps, BenchScenario};

fn control_step(c: &mut Criterion) {
    let model = HandModel::builtin_mano();
    for (name, scenario) in [
        ("control_step_free", BenchScenario::Free),
        ("control_step_holding", BenchScenario::Holding),
    ] {
        let mut world = HandWorld::new(&model, SimConfig::default()).unwrap();
        prepare(&mut world, &model, scenario).expect("scenario prepares");
        let mut rng = Xorshift::new(1);
        c.bench_function(name, |b| {
            b.iter(|| run_steps(&mut world, &model, scenario, 1, &mut rng).expect("step"))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = control_step
}
criterion_main!(benches);
