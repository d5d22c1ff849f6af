//! The op-count targets of one 10 Hz cycle of tactical.ron (predict, 8 satellites x 2 scalars,
//! 8 landmarks x 2 scalars): IR ops <= 25 % of a dense EKF doing the same sequential scalar
//! updates, and within 1.2x of the structural lower bound. Op counts are exact, so this test
//! cannot flake.

#[test]
fn tactical_cycle_meets_op_targets() {
    let model = nav_model::load_model(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../models/tactical.ron"
    ))
    .unwrap();
    let s = nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()).unwrap();
    let c = nav_synth::stats::cycle(&s, 8, 8);
    assert_eq!((c.satellites, c.landmarks), (8, 8));
    assert!(
        c.dense_ratio() <= 0.25,
        "IR {} vs dense {} = {:.3}",
        c.ir,
        c.dense,
        c.dense_ratio()
    );
    assert!(
        c.bound_ratio() <= 1.2,
        "IR {} vs bound {} = {:.3}",
        c.ir,
        c.lower_bound,
        c.bound_ratio()
    );
    // The bound is a bound on real work: the IR cannot be far below it either (that would mean
    // the count or the program is missing work).
    assert!(
        c.bound_ratio() >= 0.8,
        "IR {} suspiciously below the bound {}",
        c.ir,
        c.lower_bound
    );
}

#[test]
fn unchanged_covariance_blocks_cost_nothing_in_predict() {
    let model = nav_model::load_model(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../models/tactical.ron"
    ))
    .unwrap();
    let s = nav_synth::synthesize(&model, &nav_synth::SynthOptions::default()).unwrap();
    let predict = s.functions.iter().find(|f| f.name == "predict").unwrap();
    // Landmark-landmark blocks: Phi is the identity there and Qd zero, so predict leaves them
    // alone: no output is written for them.
    let first = model.slots[0].first_state;
    for o in &predict.program.outputs {
        if let Some(ij) = o.name.strip_prefix("new.P") {
            let (i, j) = ij.split_once('_').unwrap();
            let (i, j): (usize, usize) = (i.parse().unwrap(), j.parse().unwrap());
            assert!(
                !(i >= first && j >= first),
                "predict writes landmark block entry P{i}_{j}"
            );
        }
    }
    assert!(s.structure.p_predict_changes.nnz_upper() < s.structure.p.nnz_upper());
}
