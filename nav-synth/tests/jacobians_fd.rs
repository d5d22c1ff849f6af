#[test]
fn probe() {
    let model = nav_model::load_model(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../models/tactical.ron"
    ))
    .unwrap();
    println!("n {}", model.n_states());
    for s in &model.states {
        print!("{}:{}:{} ", s.index, s.name, s.sigma);
    }
    println!();
    for g in &model.groups {
        println!(
            "group {} {:?} {:?} slot {:?} := {}",
            g.name, g.shape, g.states, g.slot, g.dynamics
        );
    }
    for w in &model.noises {
        println!("noise {} {:?} {}", w.name, w.shape, w.density);
    }
    for i in &model.inputs {
        println!("input {} {:?}", i.name, i.shape);
    }
    for d in &model.definitions {
        println!("def {} {:?} {:?} = {}", d.name, d.shape, d.kind, d.expr);
    }
    for m in &model.measurements {
        println!(
            "meas {} kind {} slot {:?} inputs {:?} defs {:?} h {:?} sigma {:?} gate {:?}",
            m.name,
            m.kind,
            m.slot,
            m.inputs.iter().map(|i| &i.name).collect::<Vec<_>>(),
            m.definitions
                .iter()
                .map(|d| format!("{} = {}", d.name, d.expr))
                .collect::<Vec<_>>(),
            m.h.iter().map(|e| e.to_string()).collect::<Vec<_>>(),
            m.sigma,
            m.gate
        );
    }
    for b in &model.slots {
        println!(
            "slot {} {} count {} sps {} first {} unused {:?}",
            b.block, b.slot, b.count, b.states_per_slot, b.first_state, b.unused_sigma
        );
        if let Some(i) = &b.init {
            println!(
                " init inputs {:?} defs {:?} pos {} noise {:?}",
                i.inputs.iter().map(|i| &i.name).collect::<Vec<_>>(),
                i.definitions
                    .iter()
                    .map(|d| format!("{} = {}", d.name, d.expr))
                    .collect::<Vec<_>>(),
                i.position,
                i.noise
            );
        }
    }
    println!("filter {:?}", model.filter);
    let t = std::time::Instant::now();
    let d = nav_synth::derive::derive(&model, &nav_synth::SynthOptions::default()).unwrap();
    println!("derive {:?} input_vars {:?}", t.elapsed(), d.input_vars);
    for n in &d.noise {
        println!("{} {}", n.var, n.spectral_density);
    }
    for m in &d.measurements {
        println!("minputs {:?}", m.input_vars);
    }
    for i in &d.inits {
        println!(
            "init {} {} {:?} {:?}",
            i.block, i.slot, i.states, i.input_vars
        );
    }
    let t = std::time::Instant::now();
    let s = nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()).unwrap();
    println!("synth {:?}", t.elapsed());
    for f in &s.functions {
        println!(
            "{} {:?} inputs {} outputs {} first inputs {:?}",
            f.name,
            f.kind,
            f.program.inputs.len(),
            f.program.outputs.len(),
            f.program
                .inputs
                .iter()
                .rev()
                .take(12)
                .map(|i| &i.name)
                .collect::<Vec<_>>()
        );
    }
    println!("{}", s.structure.p);
}
