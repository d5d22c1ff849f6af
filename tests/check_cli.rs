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

/// `navsynth simulate` flies the demo scenario with the built-in tactical filter, prints the
/// summary (truth-compared error figures) and writes the samples; a model without a built-in
/// filter and a missing scenario are clear errors.
#[test]
fn simulate_flies_the_demo_and_reports_errors_cleanly() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out_dir = dir.path().join("sim");
    let out_arg = out_dir.to_string_lossy().into_owned();
    let out = navsynth(&[
        "simulate",
        "--model",
        "models/tactical.ron",
        "--scenario",
        "scenarios/tactical-demo.ron",
        "--runs",
        "3",
        "--out",
        &out_arg,
    ]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    for needle in [
        "final horizontal error (m)",
        "error at 10 km (% of distance)",
        "GNSS epochs",
        "spoofed pseudoranges refused",
        "Monte Carlo batch:",
        "runs (seeds)                           3 (2002..=2004)",
        "ANEES (4 dof, after 0 s)",
        "runs detecting the spoofing",
    ] {
        assert!(out.stdout.contains(needle), "{needle}: {}", out.stdout);
    }
    let csv = std::fs::read_to_string(out_dir.join("samples.csv")).expect("samples.csv");
    assert!(csv.lines().count() > 2900, "one line per 10 Hz step");
    let batch = std::fs::read_to_string(out_dir.join("batch.csv")).expect("batch.csv");
    assert_eq!(batch.lines().count(), csv.lines().count());
    for plot in [
        "track",
        "error",
        "nees",
        "error_vs_distance",
        "anees",
        "rms_error",
        "sparsity_f",
        "sparsity_h",
        "sparsity_p",
    ] {
        for ext in ["png", "svg"] {
            let path = out_dir.join(format!("{plot}.{ext}"));
            let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(
                bytes.len() > 1000,
                "{} is {} bytes",
                path.display(),
                bytes.len()
            );
        }
    }

    // An impossible scenario is refused before anything flies, naming the field and the fix.
    let impossible = dir.path().join("impossible.ron");
    let text =
        std::fs::read_to_string(navsynth_tests::repo_root().join("scenarios/tactical-demo.ron"))
            .expect("scenario")
            .replace(
                "rate_hz: 10.0,\n        track_lifetime_s",
                "rate_hz: -10.0,\n        track_lifetime_s",
            );
    assert!(text.contains("rate_hz: -10.0"), "the edit took");
    std::fs::write(&impossible, text).expect("write");
    let impossible_arg = impossible.to_string_lossy().into_owned();
    let out = navsynth(&[
        "simulate",
        "--model",
        "models/tactical.ron",
        "--scenario",
        &impossible_arg,
    ]);
    assert_eq!(out.code, 1, "{}", out.stdout);
    assert!(
        out.stderr.contains("camera.rate_hz") && !out.stdout.contains("simulated"),
        "{}",
        out.stderr
    );

    // The shipped tactical model as text that loads from anywhere (its blocks by absolute path).
    let shipped = std::fs::read_to_string(navsynth_tests::repo_root().join("models/tactical.ron"))
        .expect("model")
        .replace(
            "\"blocks/",
            &format!(
                "\"{}/",
                navsynth_tests::repo_root().join("models/blocks").display()
            ),
        );
    // Simulates the demo flight (one run) with a model written from `text`.
    let simulate_text = |file: &str, text: &str| {
        let path = dir.path().join(file);
        std::fs::write(&path, text).expect("write");
        let arg = path.to_string_lossy().into_owned();
        navsynth(&[
            "simulate",
            "--model",
            &arg,
            "--scenario",
            "scenarios/tactical-demo.ron",
            "--runs",
            "1",
        ])
    };
    let out = simulate_text(
        "other.ron",
        &shipped.replace("name: \"tactical\"", "name: \"my-uav\""),
    );
    assert_eq!(out.code, 1, "{}", out.stdout);
    assert!(
        out.stderr.contains("no filter built into the simulator"),
        "{}",
        out.stderr
    );

    // The shipped model edited after the build (same name and states, another screen window):
    // refused, since the built-in filter was generated from the file as it was. The same text
    // at another path is accepted (the fingerprint is of what the model says).
    let text = shipped.replace(
        "integrity: (landmark_ground_sigma_m: 1.0)",
        "integrity: (landmark_ground_sigma_m: 1.0, landmark_window: 20)",
    );
    assert_ne!(text, shipped, "the edit took");
    let out = simulate_text("edited.ron", &text);
    assert_eq!(out.code, 1, "{}", out.stdout);
    assert!(
        out.stderr.contains("differs from the models/tactical.ron")
            && out.stderr.contains("rebuild navsynth")
            && !out.stdout.contains("simulated"),
        "{}",
        out.stderr
    );
    let out = simulate_text("copy.ron", &shipped);
    assert_eq!(out.code, 0, "{}", out.stderr);

    let out = navsynth(&[
        "simulate",
        "--model",
        "models/tactical.ron",
        "--scenario",
        "scenarios/none.ron",
    ]);
    assert_eq!(out.code, 1);
    assert!(out.stderr.contains("scenarios/none.ron"), "{}", out.stderr);
}

/// The RAM figure in a generated crate's README, from the generator's own formula, against
/// the size of the filter struct the same model and target compile to (the tests' copies,
/// generated by build.rs): the formula counts every field, so only alignment padding (a few
/// bytes: 3 for host-compact) may separate them. Host targets only: an ARM target's figure is
/// for its 4-byte `usize`. (The figure had counted 4 scratch columns off ARM, 1,440 B short.)
#[test]
fn generated_ram_figure_is_the_filter_size() {
    use navsynth_tests::generated::{tactical_host, tactical_host_compact};
    for (target, size) in [
        ("host", std::mem::size_of::<tactical_host::Filter>()),
        (
            "host-compact",
            std::mem::size_of::<tactical_host_compact::Filter>(),
        ),
    ] {
        let dir = tempfile::tempdir().expect("temp dir");
        let out_dir = dir.path().join("crate");
        let out = navsynth(&[
            "generate",
            "--model",
            "models/tactical.ron",
            "--target",
            target,
            "--out",
            out_dir.to_str().expect("utf-8 path"),
        ]);
        assert_eq!(out.code, 0, "{target}: {}", out.stderr);
        let readme = std::fs::read_to_string(out_dir.join("README.md")).expect("README.md");
        let figure: usize = readme
            .lines()
            .find_map(|l| l.strip_prefix("- RAM of the filter state: "))
            .and_then(|rest| rest.split(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{target}: no RAM figure in\n{readme}"));
        assert!(
            figure <= size && size - figure < 16,
            "{target}: README says {figure} B, the filter is {size} B"
        );
    }
}
