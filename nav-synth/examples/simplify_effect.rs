//! How much egg simplification changes the tactical filter (fall back vs keep the best form).
fn main() {
    let model = nav_model::load_model("models/tactical.ron").unwrap();
    use nav_synth::simplify::OnLimit;
    for (simplify, on_limit) in [
        (false, OnLimit::FallBack),
        (true, OnLimit::FallBack),
        (true, OnLimit::UseBest),
    ] {
        let opts = nav_synth::SynthOptions {
            simplify,
            on_limit,
            ..Default::default()
        };
        let t = std::time::Instant::now();
        let d = nav_synth::derive::derive(&model, &opts).unwrap();
        let s = nav_synth::synthesize(&model, &opts).unwrap();
        let c = nav_synth::stats::cycle(&s, 8, 8);
        println!(
            "simplify {simplify} {on_limit:?}: {:?} entries simplified {:?}, cycle ops {}",
            t.elapsed(),
            d.simplified,
            c.ir
        );
    }
}
