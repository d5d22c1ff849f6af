//! End-to-end: `navsynth check` on every shipped model, and on a broken one.

use navsynth_tests::navsynth;

#[test]
fn shipped_models_pass_check() {
    for (model, states) in [
        ("models/tactical.ron", 45),
        ("models/navigation.ron", 45),
        ("models/mems.ron", 45),
    ] {
        let out = navsynth(&["check", "--model", model]);
        let stdout = &out.stdout;
        assert_eq!(out.code, 0, "{model}: {}", out.stderr);
        assert!(
            stdout.contains(&format!("{states} error states")),
            "{model}: {stdout}"
        );
        // The state table lists the source's state vector: 19 INS + 2 clock + 3 per slot.
        for name in [
            "x1", "x4", "alpha", "gamma", "dOz", "dKOx", "dnx", "dKnz", "d_clk", "d_clkd", "dR1_1",
            "dR3_8",
        ] {
            assert!(
                stdout
                    .lines()
                    .any(|l| l.split_whitespace().nth(1) == Some(name)),
                "{model}: no state {name}"
            );
        }
    }
}

#[test]
fn bad_model_fails_check_with_location() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.ron");
    std::fs::write(
        &path,
        "Model(name: \"bad\", includes: [Include(file: \"nowhere.ron\")])",
    )
    .unwrap();
    let out = navsynth(&["check", "--model", path.to_str().unwrap()]);
    assert_ne!(out.code, 0);
    let stderr = &out.stderr;
    assert!(stderr.contains("bad.ron:1:"), "{stderr}");
    assert!(stderr.contains("not found"), "{stderr}");
}

#[test]
fn targets_lists_every_profile() {
    let out = navsynth(&["targets"]);
    assert_eq!(out.code, 0);
    let s = &out.stdout;
    for t in ["host", "cortex-m0", "cortex-m3", "cortex-m4f", "cortex-m7"] {
        assert!(s.contains(t), "{s}");
    }
}

#[test]
fn check_stats_prints_the_three_cycle_figures() {
    let out = navsynth(&["check", "--model", "models/tactical.ron", "--stats"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    for needle in [
        "IR ops",
        "dense EKF ops",
        "structural lower bound",
        "pattern of P",
        "nonzeros: F",
    ] {
        assert!(
            out.stdout.contains(needle),
            "missing `{needle}` in\n{}",
            out.stdout
        );
    }
}
