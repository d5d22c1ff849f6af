//! The firmware example (examples/firmware) on emulated Cortex-M7 and Cortex-M4 agrees with
//! the host run of the same log (examples/firmware/replay.navlog).
//!
//! What runs: the firmware is built for `cortex-m7` (thumbv7em-none-eabihf,
//! `-C target-cpu=cortex-m7`: double-precision FPU) and `cortex-m4f` (`-C
//! target-cpu=cortex-m4`: single-precision FPU, f64 in software), run in QEMU on `mps2-an500`
//! and `mps2-an386` under a timeout, and its final nominal state (time, position, velocity,
//! attitude, clock, the 12 sensor compensation terms) and covariance diagonal, printed as
//! exact bit patterns, are compared with two host runs of the same log through the same
//! `nav_runtime::replay`:
//!
//! 1. the same f32 filter code compiled for the host (`tactical_cortex_m4f`: the generated
//!    cortex-m7 and cortex-m4f sources differ only in their first comment line), and
//! 2. the f64 compact filter (`tactical_host_compact`), the precision reference.
//!
//! Both must take the same decisions (every count printed: records, accepted / rejected /
//! excluded updates, landmark slots initialised and banned) and agree within the f32 bounds
//! derived from tests/f32_stability.rs, which bounds one cycle's f32 departure by
//! `SIGMA_BOUND` = 1e-2 relative in sigma and `STATE_BOUND` = 5e-3 sigma in the state. The
//! nominal state takes every cycle's estimate, so its departure may grow with the cycles:
//! independent departures over the log's 300 cycles give `sqrt(300) * 5e-3 = 0.087` sigma; the
//! bound is [`NOMINAL_BOUND_SIGMA`] = 0.1 sigma of the matching error state (the f64 run's
//! final sigma). The covariance diagonal must agree within `SIGMA_BOUND` in sigma, i.e. 2e-2
//! relative in variance ([`VARIANCE_BOUND`]).
//!
//! Measured (printed by the test): the cortex-m7 (hardware f64) and cortex-m4f (software f64)
//! runs are bit-identical to each other (asserted: IEEE 754 arithmetic is exact-rounded in
//! both); against the host f32 run the covariance diagonal is identical and the nominal
//! state differs only in the clock offset, by 5.7e-9 sigma (the target-dependent path behind
//! it is not identified); against the f64 run the worst nominal departure is 2.9e-4 sigma
//! (east velocity) and the worst variance departure 1.4e-5 relative; all counts equal.
//!
//! Without `qemu-system-arm` the test says so and passes, unless `CI` is set (CI installs it,
//! see .ci/run): then it fails.
//!
//! Time: two release builds of the firmware (a few minutes each on 2 cores, nothing when
//! .ci/run's `scripts/measure-firmware.sh --build` made them) and about 7 s of QEMU.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use nav_runtime::filter::ErrorStateFilter;
use nav_runtime::landmarks::NoMap;
use nav_runtime::log::LogReader;
use nav_runtime::math::Real as _;
use nav_runtime::replay::{apply_clock_prior, Replay, ReplayCounts, ReplaySettings};
use navsynth_tests::{generated, repo_root};

/// Bound on the nominal state's departure (f32 firmware vs f64 host), in sigma of the
/// matching error state.
const NOMINAL_BOUND_SIGMA: f64 = 0.1;
/// Bound on the relative departure of each covariance diagonal entry.
const VARIANCE_BOUND: f64 = 2e-2;

/// A target: navsynth profile, `-C target-cpu`, QEMU cpu and machine.
const TARGETS: [(&str, &str, &str, &str); 2] = [
    ("cortex-m7", "cortex-m7", "cortex-m7", "mps2-an500"),
    ("cortex-m4f", "cortex-m4", "cortex-m4", "mps2-an386"),
];

/// The final state of a run: named nominal values, covariance diagonal, and the count lines.
#[derive(Debug, PartialEq)]
struct Final {
    state: BTreeMap<String, f64>,
    pdiag: Vec<f64>,
    counts: Vec<String>,
}

fn log_bytes() -> Vec<u8> {
    std::fs::read(repo_root().join("examples/firmware/replay.navlog")).expect("the firmware log")
}

/// The lines the firmware prints for its counts, from the host's counts.
fn count_lines(c: &ReplayCounts) -> Vec<String> {
    vec![
        format!(
            "records imu={} altimeter={} gnss={} camera={} truth={} unknown={} predicts={}",
            c.imu, c.altimeter, c.gnss_epochs, c.camera_frames, c.truth, c.unknown, c.predicts
        ),
        format!(
            "gnss accepted={} rejected={} excluded={} dropped={}",
            c.gnss_accepted, c.gnss_rejected, c.gnss_excluded, c.gnss_dropped
        ),
        format!(
            "landmarks accepted={} rejected={} initialised={} banned={} skipped={}",
            c.landmark_accepted,
            c.landmark_rejected,
            c.landmark_initialised,
            c.landmark_banned,
            c.landmark_skipped
        ),
    ]
}

/// Replays the log on the host with generated filter module `$m`, as the firmware does.
macro_rules! host_run {
    ($m:ident) => {{
        use generated::$m as f;
        let log = log_bytes();
        let header = *LogReader::new(&log).expect("header").header();
        let mut p = f::INITIAL_P;
        if let Some(sigma) = header.clock_sigma {
            apply_clock_prior(
                &mut p,
                f::N_STATES,
                f::cov_index,
                [f::idx::D_CLK, f::idx::D_CLKD],
                sigma,
            )
            .expect("clock prior");
        }
        let filter = f::Filter::from_parts([0.0; f::N_STATES], p);
        let settings = ReplaySettings::closed_loop(
            f::INTEGRITY,
            [f::idx::X1, f::idx::X2],
            Some((f::idx::DR1_1, 3)),
        );
        let mut replay: Replay<'_, f::Filter, NoMap, 8> =
            Replay::new(&log, filter, &settings, NoMap).expect("replay");
        let counts = replay.run().expect("the host replay");
        let nav = replay.navigator();
        let state = nav
            .named_state()
            .into_iter()
            .map(|(name, v)| (name.to_string(), v))
            .collect();
        let pdiag = (0..f::N_STATES)
            .map(|i| nav.filter().covariance(i, i).expect("diagonal").to_f64())
            .collect();
        Final {
            state,
            pdiag,
            counts: count_lines(&counts),
        }
    }};
}

/// Parses the firmware's output: `state <name> <hex>`, `pdiag <i> <hex>` and the count lines.
fn parse(output: &str) -> Final {
    let mut state = BTreeMap::new();
    let mut pdiag = Vec::new();
    let mut counts = Vec::new();
    let bits = |hex: &str| f64::from_bits(u64::from_str_radix(hex, 16).expect("hex bits"));
    for line in output.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["state", name, hex] => {
                state.insert(name.to_string(), bits(hex));
            }
            ["pdiag", i, hex] => {
                assert_eq!(i.parse::<usize>().expect("index"), pdiag.len());
                pdiag.push(bits(hex));
            }
            [first, ..] if ["records", "gnss", "landmarks"].contains(first) => {
                counts.push(line.to_string())
            }
            _ => {}
        }
    }
    Final {
        state,
        pdiag,
        counts,
    }
}

fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("target"))
}

/// Builds the firmware for `profile` (the same command as `scripts/measure-firmware.sh`).
fn build(profile: &str, target_cpu: &str) -> PathBuf {
    let dir = target_dir().join("firmware").join(profile);
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo)
        .args([
            "build",
            "--release",
            "--quiet",
            "--target",
            "thumbv7em-none-eabihf",
        ])
        .args(["--features", profile])
        .current_dir(repo_root().join("examples/firmware"))
        .env("CARGO_TARGET_DIR", &dir)
        .env("RUSTFLAGS", format!("-C target-cpu={target_cpu}"))
        .status()
        .expect("cargo");
    assert!(status.success(), "building the {profile} firmware failed");
    dir.join("thumbv7em-none-eabihf/release/navsynth-firmware")
}

/// Runs `elf` in QEMU; its output, after checking the exit status and the result line.
fn run_qemu(elf: &Path, cpu: &str, machine: &str) -> String {
    let out = Command::new("timeout")
        .args([
            "600",
            "qemu-system-arm",
            "-cpu",
            cpu,
            "-machine",
            machine,
            "-nographic",
        ])
        .args([
            "-icount",
            "shift=0",
            "-semihosting-config",
            "enable=on,target=native",
        ])
        .arg("-kernel")
        .arg(elf)
        .output()
        .expect("qemu-system-arm");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success() && text.contains("result ok"),
        "{machine}: status {:?}\n{text}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

fn qemu_present() -> bool {
    Command::new("qemu-system-arm")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The error state (index) whose sigma measures each nominal value's departure, and the
/// scale from the nominal value's unit to that state's (position: radians to metres).
fn error_state_of(name: &str, lat: f64) -> Option<(usize, f64)> {
    use generated::tactical_host_compact::idx;
    let r = 6_371_000.0;
    let k = |s: &str| match s {
        "0" => 0,
        "1" => 1,
        _ => 2,
    };
    Some(match name {
        "lat" => (idx::X2, r),
        "lon" => (idx::X1, r * lat.cos()),
        "ve" => (idx::X3, 1.0),
        "vn" => (idx::X4, 1.0),
        "clk" => (idx::D_CLK, 1.0),
        "clkd" => (idx::D_CLKD, 1.0),
        _ if name.len() == 3 => {
            let (triad, axis) = name.split_at(2);
            let first = match triad {
                "gb" => idx::DOX,
                "gs" => idx::DKOX,
                "ab" => idx::DNX,
                "as" => idx::DKNX,
                _ => return None,
            };
            (first + k(axis), 1.0)
        }
        _ => return None,
    })
}

/// The worst departures of `run` from `reference`: nominal values in sigma of their error
/// state (`sigmas`: the f64 run's final covariance), and covariance diagonal entries relative.
struct Departures {
    nominal: (f64, String),
    variance: (f64, usize),
}

fn departures(run: &Final, reference: &Final, sigmas: &Final) -> Departures {
    use generated::tactical_host_compact::idx;
    let lat = reference.state["lat"];
    let mut nominal = (0.0_f64, String::new());
    let mut worse = |d: f64, name: String| {
        if d > nominal.0 {
            nominal = (d, name);
        }
    };
    for (name, v) in &run.state {
        if let Some((i, scale)) = error_state_of(name, lat) {
            worse(
                (v - reference.state[name]).abs() * scale / sigmas.pdiag[i].sqrt(),
                name.clone(),
            );
        }
    }
    let q = |s: &BTreeMap<String, f64>| {
        nav_runtime::quat::Quat::new(s["qw"], s["qx"], s["qy"], s["qz"])
    };
    let phi = (q(&run.state) * q(&reference.state).conj()).to_rotation_vector();
    for (k, i) in [idx::ALPHA, idx::BETA, idx::GAMMA].into_iter().enumerate() {
        worse(
            phi.to_array()[k].abs() / sigmas.pdiag[i].sqrt(),
            format!("attitude[{k}]"),
        );
    }
    let mut variance = (0.0_f64, 0);
    for (i, (a, b)) in run.pdiag.iter().zip(&reference.pdiag).enumerate() {
        let d = (a - b).abs() / b;
        if d > variance.0 {
            variance = (d, i);
        }
    }
    Departures { nominal, variance }
}

#[test]
fn firmware_on_qemu_matches_the_host_run() {
    if !qemu_present() {
        assert!(
            std::env::var_os("CI").is_none(),
            "qemu-system-arm is missing on CI: .ci/run must install it"
        );
        eprintln!(
            "SKIPPED firmware_qemu: qemu-system-arm not found (apt-get install -y \
             qemu-system-arm to run this test)"
        );
        return;
    }
    let host_f32 = host_run!(tactical_cortex_m4f);
    let host_f64 = host_run!(tactical_host_compact);
    let mut runs = Vec::new();
    for (profile, target_cpu, cpu, machine) in TARGETS {
        let elf = build(profile, target_cpu);
        let output = run_qemu(&elf, cpu, machine);
        let firmware = parse(&output);
        assert_eq!(firmware.state.len(), 24, "{output}");
        assert_eq!(firmware.pdiag.len(), 45, "{output}");

        for (reference, host) in [("host f32", &host_f32), ("host f64", &host_f64)] {
            assert_eq!(
                firmware.counts, host.counts,
                "{profile} vs {reference}: counts"
            );
            let d = departures(&firmware, host, &host_f64);
            println!(
                "{profile} on {machine} vs {reference}: same counts; worst nominal departure \
                 {:.2e} sigma ({}), worst variance departure {:.2e} relative (state {})",
                d.nominal.0, d.nominal.1, d.variance.0, d.variance.1
            );
            assert!(
                d.nominal.0 <= NOMINAL_BOUND_SIGMA,
                "{profile} vs {reference}: {} departs {:.3e} sigma",
                d.nominal.1,
                d.nominal.0
            );
            assert!(
                d.variance.0 <= VARIANCE_BOUND,
                "{profile} vs {reference}: P[{i},{i}] departs {:.3e} relative",
                d.variance.0,
                i = d.variance.1
            );
        }
        runs.push(firmware);
    }
    assert!(
        runs.windows(2).all(|w| w[0] == w[1]),
        "the cortex-m7 and cortex-m4f runs differ"
    );
}
