//! Synthesis time, IR size and op counts of tactical.ron with n = 4, 8, 16, 32 landmark slots.
//!
//! `cargo bench -p nav-synth --bench synthesis` prints a figures table first, then criterion's
//! timing of `synthesize` for each n.

use std::path::Path;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};

fn model_with_slots(n: u32) -> nav_model::Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/tactical.ron");
    let text = std::fs::read_to_string(&path).expect("models/tactical.ron");
    let text = text.replace("repeat: 8", &format!("repeat: {n}"));
    nav_model::load_model_str("tactical.ron", &path, &text).expect("valid model")
}

fn figures() {
    println!(
        "{:>3} {:>6} {:>10} {:>12} {:>12} {:>12} {:>10} {:>9}",
        "n", "states", "synth ms", "IR instrs", "cycle ops", "dense ops", "% dense", "x bound"
    );
    for n in [4u32, 8, 16, 32] {
        let model = model_with_slots(n);
        let t = Instant::now();
        let s =
            nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()).expect("synthesis");
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let instrs: usize = s
            .functions
            .iter()
            .map(|f| f.program.instructions.len())
            .sum();
        let c = nav_synth::stats::cycle(&s, 8, n as usize);
        println!(
            "{n:>3} {:>6} {ms:>10.0} {instrs:>12} {:>12} {:>12} {:>9.1}% {:>9.2}",
            s.n,
            c.ir,
            c.dense,
            100.0 * c.dense_ratio(),
            c.bound_ratio()
        );
    }
}

fn bench(c: &mut Criterion) {
    figures();
    let mut group = c.benchmark_group("synthesize");
    group.sample_size(10);
    for n in [4u32, 8, 16, 32] {
        let model = model_with_slots(n);
        group.bench_function(format!("tactical_n{n}"), |b| {
            b.iter(|| {
                nav_synth::synthesize(&model, &nav_synth::SynthOptions::default())
                    .expect("synthesis")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
