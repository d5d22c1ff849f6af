//! Malformed models: mutations of the shipped models, each asserting the exact diagnostic
//! (insta snapshots of the rendered report) and that nothing panics; plus bounded random
//! mutation and random-byte runs through the loader.

use std::fs;
use std::path::{Path, PathBuf};

use nav_model::load_model_str;

/// The shipped models folder.
fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

/// A scratch copy of `models/` in which one file has been changed.
struct Scratch {
    dir: tempfile::TempDir,
}

impl Scratch {
    fn new() -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        copy_dir(&models_dir(), dir.path());
        Scratch { dir }
    }
    fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }
    fn edit(&self, rel: &str, f: impl FnOnce(String) -> String) {
        let p = self.path(rel);
        let text = fs::read_to_string(&p).unwrap_or_default();
        let new = f(text.clone());
        assert_ne!(new, text, "mutation of {rel} changed nothing");
        fs::write(p, new).expect("write");
    }
    fn write_bytes(&self, rel: &str, bytes: &[u8]) {
        fs::write(self.path(rel), bytes).expect("write");
    }
    /// Load `rel` (a model file) and render its diagnostics; panics if it loads.
    fn diagnostics(&self, rel: &str) -> String {
        let p = self.path(rel);
        let text = String::from_utf8_lossy(&fs::read(&p).unwrap_or_default()).into_owned();
        match load_model_str(rel, &p, &text) {
            Ok(m) => panic!(
                "expected {rel} to be rejected, but it loaded with {} states",
                m.n_states()
            ),
            Err(d) => {
                assert!(!d.is_empty());
                d.render_plain()
            }
        }
    }
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            fs::copy(e.path(), target).unwrap();
        }
    }
}

fn replace_once(text: String, from: &str, to: &str) -> String {
    assert!(text.contains(from), "pattern `{from}` not in file");
    text.replacen(from, to, 1)
}

macro_rules! malformed {
    ($name:ident, $file:expr, $model:expr, |$t:ident| $mutation:expr) => {
        #[test]
        fn $name() {
            let s = Scratch::new();
            s.edit($file, |$t| $mutation);
            insta::assert_snapshot!(stringify!($name), s.diagnostics($model));
        }
    };
}

const TACTICAL: &str = "tactical.ron";
const INS: &str = "blocks/ins-19.ron";
const GNSS: &str = "blocks/gnss-clock.ron";
const LANDMARKS: &str = "blocks/landmarks.ron";
const CAMERA: &str = "blocks/camera.ron";

malformed!(truncated_model, TACTICAL, TACTICAL, |t| t[..t.len() / 2]
    .to_string());
malformed!(truncated_block, INS, TACTICAL, |t| t[..t.len() * 2 / 3]
    .to_string());
malformed!(empty_model, TACTICAL, TACTICAL, |_t| String::new());
malformed!(typo_in_symbol, INS, TACTICAL, |t| replace_once(
    t,
    "dynamics: \"x3\"",
    "dynamics: \"x33\""
));
malformed!(typo_in_definition_symbol, INS, TACTICAL, |t| replace_once(
    t,
    "\"f_n = C_bn * f_b\"",
    "\"f_n = C_bm * f_b\""
));
malformed!(typo_in_function, INS, TACTICAL, |t| replace_once(
    t,
    "skew(f_n) * phi",
    "skwe(f_n) * phi"
));
malformed!(typo_in_field_name, GNSS, TACTICAL, |t| replace_once(
    t,
    "sigma: [\"sigma_pr\"]",
    "sigm: [\"sigma_pr\"]"
));
malformed!(typo_in_variant, GNSS, TACTICAL, |t| replace_once(
    t,
    "gate: FalseAlarm(0.001),",
    "gate: FalsAlarm(0.001),"
));
malformed!(typo_in_setting, TACTICAL, TACTICAL, |t| replace_once(
    t,
    "Set(name: \"gyro_arw\"",
    "Set(name: \"gyro_arv\""
));
malformed!(wrong_shape_dynamics, INS, TACTICAL, |t| replace_once(
    t,
    "dynamics: \"x3\"",
    "dynamics: \"dv\""
));
malformed!(vector_times_vector, INS, TACTICAL, |t| replace_once(
    t,
    "\"f_n = C_bn * f_b\"",
    "\"f_n = f_b * f_b\""
));
malformed!(wrong_shape_sum, INS, TACTICAL, |t| replace_once(
    t,
    "\"w_in = w_ie + w_en\"",
    "\"w_in = w_ie + lat\""
));
malformed!(wrong_shape_measurement, GNSS, TACTICAL, |t| replace_once(
    t,
    "h: [\"norm(r_sat - r_e_t) + clk_t\"]",
    "h: [\"r_sat - r_e_t\"]"
));
malformed!(wrong_arity, INS, TACTICAL, |t| replace_once(
    t,
    "\"C1 = rot_enu_to_ecef(lat, lon)\"",
    "\"C1 = rot_enu_to_ecef(lat)\""
));
malformed!(bad_index, INS, TACTICAL, |t| replace_once(
    t,
    "dv_dot[1] + w_a[1]",
    "dv_dot[3] + w_a[1]"
));
malformed!(unbalanced_parens, INS, TACTICAL, |t| replace_once(
    t,
    "\"R_N = a_wgs84 / sqrt(1 - e2_wgs84 * sin(lat)^2)\"",
    "\"R_N = a_wgs84 / sqrt(1 - e2_wgs84 * sin(lat)^2\""
));
malformed!(missing_operand, INS, TACTICAL, |t| replace_once(
    t,
    "\"w_in = w_ie + w_en\"",
    "\"w_in = w_ie + \""
));
malformed!(cyclic_definitions, INS, TACTICAL, |t| replace_once(
    t,
    "\"w_in = w_ie + w_en\"",
    "\"w_in = w_ie + w_en + cross(w_in, w_ie)\""
));
malformed!(cyclic_pair, INS, TACTICAL, |t| replace_once(
    t,
    "\"f_n = C_bn * f_b\"",
    "\"f_n = C_bn * f_b2\",\n        \"f_b2 = transpose(C_bn) * f_n\""
));
malformed!(duplicate_state, INS, TACTICAL, |t| replace_once(
    t,
    "State(name: \"x2\"",
    "State(name: \"x1\""
));
malformed!(duplicate_definition, INS, TACTICAL, |t| replace_once(
    t,
    "\"f_n = C_bn * f_b\"",
    "\"R_N = C_bn * f_b\""
));
malformed!(duplicate_parameter_across_blocks, GNSS, TACTICAL, |t| {
    replace_once(
        t,
        "Parameter(name: \"c_light\"",
        "Parameter(name: \"omega_ie\"",
    )
});
malformed!(measurement_touches_no_state, GNSS, TACTICAL, |t| {
    replace_once(
        t,
        "h: [\"norm(r_sat - r_e_t) + clk_t\"]",
        "h: [\"norm(r_sat - r_e) + clk\"]",
    )
});
malformed!(negative_sigma, TACTICAL, TACTICAL, |t| replace_once(
    t,
    "value: 3.0, unit: \"m\", source: \"GNSS-aided alignment\"",
    "value: -3.0, unit: \"m\", source: \"GNSS-aided alignment\""
));
malformed!(zero_sigma, TACTICAL, TACTICAL, |t| replace_once(
    t,
    "Set(name: \"sigma_pr\", value: 3.0",
    "Set(name: \"sigma_pr\", value: 0.0"
));
malformed!(sigma_not_constant, INS, TACTICAL, |t| replace_once(
    t,
    "sigma: \"sigma_vel0\", dynamics: \"dv_dot[0]",
    "sigma: \"sigma_vel0 * lat\", dynamics: \"dv_dot[0]"
));
malformed!(negative_correlation_time, TACTICAL, TACTICAL, |t| {
    replace_once(
        t,
        "    set: [\n",
        "    set: [\n        Set(name: \"gyro_bias_tau\", value: -1.0, unit: \"s\"),\n",
    )
});
malformed!(huge_repeat, TACTICAL, TACTICAL, |t| replace_once(
    t,
    "repeat: 8",
    "repeat: 100000"
));
malformed!(zero_repeat, TACTICAL, TACTICAL, |t| replace_once(
    t,
    "repeat: 8",
    "repeat: 0"
));
malformed!(repeat_non_slot_block, TACTICAL, TACTICAL, |t| replace_once(
    t,
    "Include(file: \"blocks/gnss-clock.ron\")",
    "Include(file: \"blocks/gnss-clock.ron\", repeat: 3)"
));
malformed!(missing_include, TACTICAL, TACTICAL, |t| replace_once(
    t,
    "blocks/gnss-clock.ron",
    "blocks/gnss-clok.ron"
));
malformed!(include_cycle, CAMERA, TACTICAL, |t| replace_once(
    t,
    "    name: \"camera\",",
    "    name: \"camera\",\n    includes: [Include(file: \"landmarks.ron\")],"
));
malformed!(bad_unit, TACTICAL, TACTICAL, |t| replace_once(
    t,
    "unit: \"deg/sqrt(h)\"",
    "unit: \"deg/sqrt(hour)\""
));
malformed!(parameter_without_value, TACTICAL, TACTICAL, |t| {
    replace_once(t, "        Set(name: \"sigma_px\", value: 1.0, unit: \"px\", source: \"feature-tracker noise\"),\n", "")
});
malformed!(truth_of_non_input, INS, TACTICAL, |t| replace_once(
    t,
    "Truth(name: \"lat_t\", nominal: \"lat\"",
    "Truth(name: \"lat_t\", nominal: \"R_M\""
));
malformed!(truth_shape_mismatch, INS, TACTICAL, |t| replace_once(
    t,
    "expr: \"v_n - [x3, x4, 0]\"",
    "expr: \"x3\""
));
malformed!(
    wrong_component_count,
    LANDMARKS,
    TACTICAL,
    |t| replace_once(
        t,
        "components: [\"dR1\", \"dR2\", \"dR3\"]",
        "components: [\"dR1\", \"dR2\"]"
    )
);
malformed!(sigma_count_mismatch, LANDMARKS, TACTICAL, |t| replace_once(
    t,
    "sigma: [\"sigma_px / focal_px\"]",
    "sigma: [\"sigma_px\", \"sigma_px\", \"sigma_px\"]"
));
malformed!(definition_without_equals, INS, TACTICAL, |t| replace_once(
    t,
    "\"f_n = C_bn * f_b\"",
    "\"f_n C_bn * f_b\""
));
malformed!(unknown_gate_value, GNSS, TACTICAL, |t| replace_once(
    t,
    "gate: FalseAlarm(0.001),",
    "gate: FalseAlarm(1.5),"
));
malformed!(missing_required_field, LANDMARKS, TACTICAL, |t| {
    replace_once(
        t,
        "            unit: \"m\",\n            sigma: \"sigma_landmark0\",",
        "            sigma: \"sigma_landmark0\",",
    )
});

/// The `filter:` line of tactical.ron, after which the integrity tests add their section.
const FILTER_LINE: &str = "    filter: (rate_hz: 10.0, discretisation: SecondOrder),\n";

/// The shipped model's own `integrity:` line (it sets only the ground sigma), which the
/// integrity tests replace with theirs.
const SHIPPED_INTEGRITY_LINE: &str = "    integrity: (landmark_ground_sigma_m: 1.0),\n";

/// tactical.ron with its `integrity: (...)` section replaced by one holding `settings` (every
/// other threshold at its default).
fn with_integrity(text: String, settings: &str) -> String {
    let text = replace_once(text, SHIPPED_INTEGRITY_LINE, "");
    replace_once(
        text,
        FILTER_LINE,
        &format!("{FILTER_LINE}    integrity: (\n        {settings}\n    ),\n"),
    )
}

// One test per rule of the runtime's `IntegrityConfig::validate`, which the loader mirrors.
malformed!(integrity_probability_above_half, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "gnss_min_satellites: 6,\n        gnss_false_alarm: 0.6,")
});
malformed!(
    integrity_probability_exactly_half,
    TACTICAL,
    TACTICAL,
    |t| { with_integrity(t, "landmark_false_alarm: 0.5,") }
);
malformed!(integrity_probability_zero, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "missed_detection: 0.0,")
});
malformed!(integrity_probability_nan, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "gnss_false_alarm: NaN,")
});
malformed!(integrity_share_above_one, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "gate_reject_share_alarm: 1.5,")
});
malformed!(integrity_share_negative, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "landmark_max_reject_share: -0.1,")
});
malformed!(integrity_alert_limit_zero, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "horizontal_alert_limit_m: 0.0,")
});
malformed!(integrity_ground_sigma_infinite, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "landmark_ground_sigma_m: inf,")
});
malformed!(integrity_too_few_satellites, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "gnss_min_satellites: 4,")
});
malformed!(integrity_zero_track_length, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "landmark_min_track: 0,")
});
malformed!(integrity_short_window, TACTICAL, TACTICAL, |t| {
    with_integrity(t, "landmark_window: 2,")
});
malformed!(integrity_several_fields, TACTICAL, TACTICAL, |t| {
    with_integrity(
        t,
        "landmark_window: 1, gnss_min_satellites: 3,\n        missed_detection: 0.9,",
    )
});

/// Every boundary value the runtime accepts loads: the loader is not stricter than the
/// runtime.
#[test]
fn integrity_boundaries_load() {
    let s = Scratch::new();
    s.edit(TACTICAL, |t| {
        with_integrity(
            t,
            "gnss_false_alarm: 0.4999, missed_detection: 1e-300, landmark_false_alarm: 1e-9,\n        \
             gnss_min_satellites: 5, landmark_min_track: 1, landmark_window: 3,\n        \
             landmark_max_reject_share: 0.0, gate_reject_share_alarm: 1.0, landmark_min_used: 0,\n        \
             horizontal_alert_limit_m: 1e-6, landmark_ground_sigma_m: 1e-6,",
        )
    });
    let p = s.path(TACTICAL);
    let text = fs::read_to_string(&p).unwrap();
    let model =
        load_model_str(TACTICAL, &p, &text).unwrap_or_else(|d| panic!("{}", d.render_plain()));
    assert_eq!(model.integrity.gnss_min_satellites, 5);
    assert_eq!(model.integrity.gnss_false_alarm, 0.4999);
}

#[test]
fn garbage_bytes() {
    let s = Scratch::new();
    s.write_bytes(
        TACTICAL,
        &[
            0xff, 0xfe, 0x00, b'M', b'o', b'd', b'e', b'l', b'(', 0x80, 0x81,
        ],
    );
    insta::assert_snapshot!("garbage_bytes", s.diagnostics(TACTICAL));
}

#[test]
fn shipped_models_load() {
    // The EuRoC MAV's model adds the vertical channel's two states.
    for (m, extra) in [
        ("tactical.ron", 0),
        ("navigation.ron", 0),
        ("mems.ron", 0),
        ("euroc-mav.ron", 2),
    ] {
        let path = models_dir().join(m);
        let model =
            nav_model::load_model(&path).unwrap_or_else(|d| panic!("{m}: {}", d.render_plain()));
        assert_eq!(model.n_states(), 19 + 2 + 3 * 8 + extra, "{m}");
    }
}

/// A tiny deterministic generator, so the bounded fuzz runs are reproducible.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Random byte-level mutations of every shipped file: the loader must return (Ok or Err),
/// never panic. Bounded by count, not time, so it cannot flake.
#[test]
fn random_mutations_never_panic() {
    let files = [TACTICAL, INS, GNSS, LANDMARKS, CAMERA];
    let s = Scratch::new();
    let originals: Vec<Vec<u8>> = files.iter().map(|f| fs::read(s.path(f)).unwrap()).collect();
    let alphabet = b"()[]{}:,\"'/*+-^._ 0123456789eE abcxyzXYZ\n\\#r";
    let mut rng = Lcg(0x5eed);
    for round in 0..300 {
        let which = rng.below(files.len());
        let mut bytes = originals[which].clone();
        for _ in 0..1 + rng.below(4) {
            let pos = rng.below(bytes.len());
            match rng.below(4) {
                0 => {
                    bytes.remove(pos);
                }
                1 => bytes.insert(pos, alphabet[rng.below(alphabet.len())]),
                2 => bytes[pos] = alphabet[rng.below(alphabet.len())],
                _ => bytes.truncate(pos),
            }
            if bytes.is_empty() {
                break;
            }
        }
        s.write_bytes(files[which], &bytes);
        let p = s.path(TACTICAL);
        let text = String::from_utf8_lossy(&fs::read(&p).unwrap()).into_owned();
        let result = std::panic::catch_unwind(|| load_model_str(TACTICAL, &p, &text).map(|_| ()));
        assert!(
            result.is_ok(),
            "panic in round {round} mutating {}",
            files[which]
        );
        if let Ok(Err(d)) = result {
            let _ = d.render_plain();
        }
        s.write_bytes(files[which], &originals[which]);
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 200, ..Default::default() })]
    /// Random bytes as a model file: an error, never a panic.
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let r = load_model_str("random.ron", Path::new("/nonexistent/random.ron"), &text);
        proptest::prop_assert!(r.is_err());
    }
}
