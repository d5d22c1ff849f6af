//! navsynth firmware example: the tactical filter, generated for this target by `build.rs`
//! through `nav_codegen::Builder`, in a cortex-m-rt binary that replays a recorded flight
//! (`replay.navlog`, written by nav-sim, embedded with `include_bytes!`) through
//! nav-runtime's `Replay`: INS + filter + GNSS fault detection + landmarks, exactly the host
//! code. It prints a summary over semihosting (counts, instruction tallies, stack peak, and
//! the final nominal state and covariance diagonal as exact bit patterns for the host-side
//! comparison in tests/firmware_qemu.rs) and exits with status 0, or 1 on any error.
//!
//! Run (README.md): `cargo run --release --target thumbv7em-none-eabihf --features cortex-m7`
//! in this folder, with the runner of `.cargo/config.toml` (QEMU `mps2-an500`).
#![no_std]
#![no_main]

mod clock;
mod stack;
mod timed;

use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hprintln};
use nav_runtime::filter::{ErrorStateFilter, LandmarkFilter};
use nav_runtime::landmarks::NoMap;
use nav_runtime::log::LogReader;
use nav_runtime::math::Real as _;
use nav_runtime::replay::{apply_clock_prior, Replay, ReplaySettings, Step};

use timed::{Tally, Timed};

/// The generated filter (`$OUT_DIR/filter.rs`, written by `build.rs`).
#[allow(clippy::all, clippy::pedantic, missing_docs, dead_code)]
mod filter {
    include!(concat!(env!("OUT_DIR"), "/filter.rs"));
}

/// The recorded flight (regenerate: see README.md).
static LOG: &[u8] = include_bytes!("../replay.navlog");

/// Landmark slots the navigator manages (the model's).
const SLOTS: usize = <filter::Filter as LandmarkFilter>::SLOTS;

/// Instructions of the 10 Hz cycles (from the end of one filter predict to the end of the
/// next, so each holds one predict and one tick's measurements).
#[derive(Default)]
struct Cycles {
    all: Tally,
    with_gnss: Tally,
    current: u64,
    current_has_gnss: bool,
}

impl Cycles {
    fn close(&mut self) {
        self.all.calls += 1;
        self.all.total += self.current;
        self.all.max = self.all.max.max(self.current);
        if self.current_has_gnss {
            self.with_gnss.calls += 1;
            self.with_gnss.total += self.current;
            self.with_gnss.max = self.with_gnss.max.max(self.current);
        }
        self.current = 0;
        self.current_has_gnss = false;
    }
}

fn print_tally(name: &str, t: &Tally) {
    hprintln!(
        "insn {} calls={} mean={} max={} min={}",
        name,
        t.calls,
        t.mean(),
        t.max,
        t.min
    );
}

#[entry]
fn main() -> ! {
    stack::paint();
    let peripherals = cortex_m::Peripherals::take();
    let Some(p) = peripherals else {
        fail("no core peripherals")
    };
    clock::start(p.SYST);
    let calibration_ticks = clock::calibrate();
    // Instructions per SysTick tick (the emulated clock's ns per tick under -icount shift=0).
    let per_tick = (u64::from(clock::CALIBRATION_INSTRUCTIONS) + calibration_ticks / 2)
        / calibration_ticks.max(1);
    hprintln!(
        "navsynth-firmware profile={} model={} states={} slots={} log_bytes={}",
        env!("NAVSYNTH_PROFILE"),
        env!("NAVSYNTH_MODEL_NAME"),
        filter::N_STATES,
        SLOTS,
        LOG.len()
    );
    hprintln!(
        "calibration instructions={} ticks={} per_tick={}",
        clock::CALIBRATION_INSTRUCTIONS,
        calibration_ticks,
        per_tick
    );

    let settings = ReplaySettings::closed_loop(
        filter::INTEGRITY,
        [filter::idx::X1, filter::idx::X2],
        Some((filter::idx::DR1_1, 3)),
    );
    let filter = match initial_filter(LOG) {
        Ok(f) => Timed::new(f, per_tick),
        Err(why) => fail(why),
    };
    let mut replay: Replay<'_, Timed<filter::Filter>, NoMap, SLOTS> =
        match Replay::new(LOG, filter, &settings, NoMap) {
            Ok(r) => r,
            Err(e) => {
                hprintln!("error: {}", e);
                fail("the replay did not start")
            }
        };
    let mut cycles = Cycles::default();
    let run_start = clock::ticks();
    loop {
        let start = clock::ticks();
        let step = replay.step();
        cycles.current += clock::ticks().saturating_sub(start) * per_tick;
        match step {
            None => break,
            Some(Ok(Step::Imu { predicted: true })) => cycles.close(),
            Some(Ok(Step::Gnss(_))) => cycles.current_has_gnss = true,
            Some(Ok(_)) => {}
            Some(Err(e)) => {
                hprintln!("error: {}", e);
                fail("the replay stopped on an error")
            }
        }
    }
    let run_instructions = clock::ticks().saturating_sub(run_start) * per_tick;
    report(&replay, &cycles, run_instructions);
    debug::exit(debug::EXIT_SUCCESS);
    loop {
        cortex_m::asm::wfi();
    }
}

/// The filter at its initial covariance, with the log's first-fix clock prior if it has one.
fn initial_filter(log: &[u8]) -> Result<filter::Filter, &'static str> {
    let header = *LogReader::new(log)
        .map_err(|_| "the log's header is unreadable")?
        .header();
    let mut p = filter::INITIAL_P;
    if let Some(sigma) = header.clock_sigma {
        apply_clock_prior(
            &mut p,
            filter::N_STATES,
            filter::cov_index,
            [filter::idx::D_CLK, filter::idx::D_CLKD],
            sigma,
        )
        .map_err(|_| "the log's clock prior does not fit the filter")?;
    }
    Ok(filter::Filter::from_parts([0.0; filter::N_STATES], p))
}

fn report(replay: &Replay<'_, Timed<filter::Filter>, NoMap, SLOTS>, cycles: &Cycles, run: u64) {
    let c = replay.counts();
    hprintln!(
        "records imu={} altimeter={} gnss={} camera={} truth={} unknown={} predicts={}",
        c.imu,
        c.altimeter,
        c.gnss_epochs,
        c.camera_frames,
        c.truth,
        c.unknown,
        c.predicts
    );
    hprintln!(
        "gnss accepted={} rejected={} excluded={} dropped={}",
        c.gnss_accepted,
        c.gnss_rejected,
        c.gnss_excluded,
        c.gnss_dropped
    );
    hprintln!(
        "landmarks accepted={} rejected={} initialised={} banned={} skipped={}",
        c.landmark_accepted,
        c.landmark_rejected,
        c.landmark_initialised,
        c.landmark_banned,
        c.landmark_skipped
    );
    // Millimetres as integers: no float formatting in the image (it would add ~40 KB).
    let mm = |m: f64| libm::round(m * 1000.0) as i64;
    let (e, n) = c.last_truth_error_m.unwrap_or((f64::NAN, f64::NAN));
    hprintln!(
        "truth last_error_mm east={} north={} max_error_mm={}",
        mm(e),
        mm(n),
        mm(c.max_truth_error_m)
    );
    let t = &replay.navigator().filter().tallies;
    print_tally("predict", &t.predict);
    print_tally("pseudorange", &t.pseudorange);
    print_tally("pseudorange_rate", &t.pseudorange_rate);
    print_tally("landmark", &t.landmark);
    print_tally("rejected_update", &t.rejected);
    print_tally("landmark_init", &t.landmark_init);
    print_tally("settle", &t.settle);
    print_tally(
        "estimate_read",
        &replay.navigator().filter().estimate_reads(),
    );
    print_tally("cycle", &cycles.all);
    print_tally("cycle_with_gnss", &cycles.with_gnss);
    hprintln!("insn run total={}", run);
    hprintln!("stack peak_bytes={} top={:#x}", stack::peak(), stack::top());

    // The final nominal state and covariance diagonal, as exact bit patterns.
    let nav = replay.navigator();
    for (name, v) in nav.named_state() {
        hprintln!("state {} {:016x}", name, v.to_bits());
    }
    let f = nav.filter().inner();
    for i in 0..filter::N_STATES {
        let p = f.covariance(i, i).map_or(f64::NAN, |v| v.to_f64());
        hprintln!("pdiag {} {:016x}", i, p.to_bits());
    }
    let usable = c.predicts > 0 && c.gnss_accepted > 0 && c.imu > 0;
    if !usable {
        fail("the replay used no data");
    }
    hprintln!("result ok");
}

fn fail(why: &str) -> ! {
    hprintln!("result failed: {}", why);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

#[exception]
unsafe fn HardFault(frame: &ExceptionFrame) -> ! {
    hprintln!("hard fault at pc={:#010x}", frame.pc());
    fail("hard fault")
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("panic: {}", info);
    fail("panic")
}
