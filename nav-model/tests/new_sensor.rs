//! A new sensor is a new block file: a model that includes `blocks/magnetic-heading.ron` gains
//! its measurement without any Rust code change.

use std::path::Path;

#[test]
fn a_compass_block_adds_a_measurement() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let text = std::fs::read_to_string(dir.join("tactical.ron")).unwrap();
    let text = text.replace(
        "Include(file: \"blocks/gnss-clock.ron\"),",
        "Include(file: \"blocks/gnss-clock.ron\"),\n        Include(file: \"blocks/magnetic-heading.ron\"),",
    );
    let model = nav_model::load_model_str("tactical.ron", &dir.join("tactical.ron"), &text)
        .unwrap_or_else(|d| panic!("{}", d.render_plain()));
    let heading = model.measurement("heading").expect("heading measurement");
    assert_eq!(heading.h.len(), 1);
    // It depends on the attitude errors only (through C_t).
    let names: Vec<&str> = heading
        .states
        .iter()
        .map(|&i| model.states[i].name.as_str())
        .collect();
    assert_eq!(names, ["alpha", "beta", "gamma"]);
    assert!((heading.sigma[0] - 2f64.to_radians()).abs() < 1e-12);
    assert_eq!(model.n_states(), 45);
}
