//! Link-time proof that the generated filter has no panic path.
//!
//! The binary calls every function of the filter that `build.rs` generated (predict, every
//! update in both its measured and its innovation form, every landmark init and drop, and the
//! nav-runtime trait methods), on values the optimiser cannot see (volatile reads of statics),
//! through function pointers it cannot see through (`black_box`), so every function is
//! compiled in full and nothing is const-folded away. The panic handler calls a function that
//! is declared but defined nowhere: if any panic path survives optimisation, the link fails
//! with an undefined symbol. To find the culprit, link anyway with
//! `RUSTFLAGS="-C link-arg=--noinhibit-exec"` and look in `llvm-objdump -d -C` for the
//! function that calls `core::panicking::*` (checked on `panic-canary`: it shows `main`
//! calling `core::panicking::panic_bounds_check`).
//!
//! `src/bin/panic_canary.rs` is the control: the same trap under a binary that does contain a
//! panic path, which must fail to link (`scripts/check-generated-targets.sh` checks both).
//!
//! Build: `cargo build --release --target thumbv7em-none-eabihf` in this folder. The binary is
//! never meant to run; it only has to link.
#![no_std]
#![no_main]

use core::hint::black_box;
use core::ptr::read_volatile;

use cortex_m_rt::entry;
use nav_runtime::filter::{
    FilterError, GnssFilter, InsErrorFilter, LandmarkFilter, NavSnapshot, Outcome,
};

/// The generated filter (`$OUT_DIR/filter.rs`, written by `build.rs`).
// The generated code is linted where it is a crate of its own (scripts/check-generated-
// targets.sh runs clippy on it); here it only has to link.
#[allow(clippy::all, clippy::pedantic)]
pub mod filter {
    include!(concat!(env!("OUT_DIR"), "/filter.rs"));
}

use filter::{
    Filter, Inputs, LandmarkInitInputs, LandmarkInputs, PseudorangeInputs, PseudorangeRateInputs,
    Real,
};

// The "unknown" inputs. Plausible values (a drone at 55 deg N, level, flying east at 20 m/s)
// so that a reader of a disassembly sees realistic paths, but the optimiser must treat them
// as arbitrary: each is read with `read_volatile`.

/// INS solution of one step.
static SNAPSHOT: NavSnapshot<Real> = NavSnapshot {
    lat: 0.96,
    lon: 0.65,
    h: 120.0,
    v_n: [20.0, 0.5, 0.0],
    c_bn: [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
    f_b: [0.1, -0.05, -9.81],
    w_b: [0.001, -0.002, 0.01],
    r_e: [150.0, -80.0, 40.0],
    clk: 3.0,
    clkd: 0.1,
};
/// Filter time step, s.
static DT: Real = 0.1;
/// A satellite position (relative to the local origin), m, and velocity, m/s.
static SATELLITE: ([Real; 3], [Real; 3]) = ([-1.2e7, 1.5e7, 1.8e7], [1800.0, -600.0, 2400.0]);
/// A pseudorange, its rate, and their innovations.
static GNSS_VALUES: [Real; 4] = [2.3e7, -410.0, 2.5, -0.05];
/// A landmark reference position (relative to the local origin), m.
static LANDMARK: [Real; 3] = [180.0, -60.0, -90.0];
/// A normalised image point, the terrain height under it (m), and a map sigma (m).
static IMAGE: [Real; 4] = [0.01, -0.02, 0.0, 2.0];
/// The terrain gradient under the image point (dh/dE, dh/dN).
static SLOPE: [Real; 2] = [0.02, -0.01];
/// The first landmark slot index to exercise (0); slots run to one past the last, so the
/// `BadSlot` arm of every dispatcher is compiled too.
static FIRST_SLOT: usize = 0;

/// Reads a static so the optimiser cannot know its value.
fn opaque<T: Copy>(value: &'static T) -> T {
    // SAFETY: a reference to a static is valid, aligned and initialised for the whole program.
    unsafe { read_volatile(value) }
}

/// Keeps an outcome alive so its computation is not removed as dead.
fn consume<const D: usize>(result: Result<Outcome<Real, D>, FilterError>) {
    black_box(result.ok());
}

#[entry]
fn main() -> ! {
    let mut filter = black_box(Filter::new());
    let snapshot = opaque(&SNAPSHOT);
    let inputs = Inputs::from(&snapshot);
    let dt = opaque(&DT);
    let (r_sat, v_sat) = opaque(&SATELLITE);
    let [pr, prr, pr_innovation, prr_innovation] = opaque(&GNSS_VALUES);
    let p_ref = opaque(&LANDMARK);
    let [u, v, h_ground, sigma_map] = opaque(&IMAGE);
    let [slope_e, slope_n] = opaque(&SLOPE);
    let first_slot = opaque(&FIRST_SLOT);

    // Inherent API, each method through an opaque function pointer: no inlining, no
    // specialisation on the call site.
    let predict: fn(&mut Filter, &Inputs, Real) -> Result<(), FilterError> =
        black_box(Filter::predict);
    black_box(predict(&mut filter, &inputs, dt).ok());

    let pr_inputs = PseudorangeInputs { r_sat };
    let prr_inputs = PseudorangeRateInputs { r_sat, v_sat };
    let update_pr: fn(&mut Filter, &Inputs, &PseudorangeInputs, [Real; 1]) -> _ =
        black_box(Filter::update_pseudorange);
    consume(update_pr(&mut filter, &inputs, &pr_inputs, [pr]));
    let update_pr_innovation: fn(&mut Filter, &Inputs, &PseudorangeInputs, [Real; 1]) -> _ =
        black_box(Filter::update_pseudorange_innovation);
    consume(update_pr_innovation(
        &mut filter,
        &inputs,
        &pr_inputs,
        [pr_innovation],
    ));
    let update_prr: fn(&mut Filter, &Inputs, &PseudorangeRateInputs, [Real; 1]) -> _ =
        black_box(Filter::update_pseudorange_rate);
    consume(update_prr(&mut filter, &inputs, &prr_inputs, [prr]));
    let update_prr_innovation: fn(&mut Filter, &Inputs, &PseudorangeRateInputs, [Real; 1]) -> _ =
        black_box(Filter::update_pseudorange_rate_innovation);
    consume(update_prr_innovation(
        &mut filter,
        &inputs,
        &prr_inputs,
        [prr_innovation],
    ));

    // Every landmark slot, and one past the last, through the slot dispatchers (which call
    // each slot's own function).
    let landmark = LandmarkInputs { p: p_ref };
    let init = LandmarkInitInputs {
        u,
        v,
        h_ground,
        slope_e,
        slope_n,
    };
    let init_building: fn(&mut Filter, usize, &Inputs, &LandmarkInitInputs) -> _ =
        black_box(Filter::init_landmark_map_building);
    let init_based: fn(&mut Filter, usize, Real) -> _ = black_box(Filter::init_landmark_map_based);
    let update_landmark: fn(&mut Filter, usize, &Inputs, &LandmarkInputs, [Real; 2]) -> _ =
        black_box(Filter::update_landmark);
    let drop_landmark: fn(&mut Filter, usize) -> _ = black_box(Filter::drop_landmark);
    for k in 0..=<Filter as LandmarkFilter>::SLOTS {
        let slot = black_box(first_slot.wrapping_add(k));
        black_box(init_building(&mut filter, slot, &inputs, &init).ok());
        consume(update_landmark(
            &mut filter,
            slot,
            &inputs,
            &landmark,
            [u, v],
        ));
        black_box(drop_landmark(&mut filter, slot).ok());
        black_box(init_based(&mut filter, slot, sigma_map).ok());
    }

    // nav-runtime's traits, as generic runtime code sees the filter.
    exercise_traits(&mut filter, &inputs, dt, r_sat, v_sat, [u, v], first_slot);

    black_box(&filter);
    loop {
        black_box(());
    }
}

/// Calls every trait method once, generically, as runtime code would.
fn exercise_traits<F>(
    filter: &mut F,
    inputs: &F::Inputs,
    dt: F::Real,
    r_sat: [F::Real; 3],
    v_sat: [F::Real; 3],
    z: [F::Real; 2],
    slot: usize,
) where
    F: GnssFilter + InsErrorFilter + LandmarkFilter,
{
    black_box(filter.predict(inputs, dt).ok());
    black_box(filter.update_pseudorange(inputs, r_sat, z[0]).ok());
    black_box(
        filter
            .update_pseudorange_rate(inputs, r_sat, v_sat, z[1])
            .ok(),
    );
    black_box(
        filter
            .init_landmark_map_building(slot, inputs, z, z[0], z)
            .ok(),
    );
    black_box(filter.update_landmark(slot, inputs, r_sat, z).ok());
    black_box(filter.init_landmark_map_based(slot, z[1]).ok());
    black_box(filter.drop_landmark(slot).ok());
    let i = black_box(slot);
    black_box(filter.state(i));
    black_box(filter.covariance(i, black_box(i.wrapping_add(3))));
    black_box(filter.ins_correction());
    black_box(filter.clock_errors());
    filter.reset_ins_errors();
    filter.reset_clock_errors();
    filter.reset_state();
}

/// The panic handler that turns a surviving panic path into a link error.
mod panic_trap;
