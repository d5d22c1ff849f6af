//! Synthesise a model and print the size and op counts of every function.
fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "models/tactical.ron".into());
    let model = nav_model::load_model(&path).unwrap_or_else(|d| panic!("{}", d.render_plain()));
    let t = std::time::Instant::now();
    let s = nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()).unwrap();
    println!(
        "synthesis {:?}, P nnz upper {}",
        t.elapsed(),
        s.structure.p.nnz_upper()
    );
    for f in &s.functions {
        println!("{:<40} {}", f.name, f.op_counts());
    }
}
