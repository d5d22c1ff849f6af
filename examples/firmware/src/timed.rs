//! A filter wrapper that counts the instructions of every filter call the navigator makes
//! (through [`crate::clock`]), per kind of call; accepted updates are counted apart from
//! gate rejections, since only they run the covariance update.

use nav_runtime::filter::{
    ErrorStateFilter, FilterError, GnssFilter, InsErrorFilter, LandmarkFilter, Outcome,
};
use nav_runtime::ins::Correction;

use core::cell::Cell;

use crate::clock;

/// Instructions of one kind of call: how many, their sum and the largest.
#[derive(Clone, Copy, Debug, Default)]
pub struct Tally {
    /// Calls.
    pub calls: u32,
    /// Sum of their instructions.
    pub total: u64,
    /// Largest single call.
    pub max: u64,
    /// Smallest single call (0 without calls).
    pub min: u64,
}

impl Tally {
    fn add(&mut self, instructions: u64) {
        self.min = if self.calls == 0 {
            instructions
        } else {
            self.min.min(instructions)
        };
        self.calls += 1;
        self.total += instructions;
        self.max = self.max.max(instructions);
    }

    /// Mean instructions per call (0 without calls).
    pub fn mean(&self) -> u64 {
        self.total / u64::from(self.calls.max(1))
    }
}

/// Tallies per kind of filter call.
#[derive(Clone, Copy, Debug, Default)]
pub struct FilterTallies {
    /// `predict`.
    pub predict: Tally,
    /// Pseudorange updates the gate accepted.
    pub pseudorange: Tally,
    /// Pseudorange-rate updates the gate accepted.
    pub pseudorange_rate: Tally,
    /// Landmark (2-component image point) updates the gate accepted.
    pub landmark: Tally,
    /// Updates of any kind the gate rejected.
    pub rejected: Tally,
    /// Map-building landmark initialisations.
    pub landmark_init: Tally,
    /// The closed loop's `settle_state` (adding a held state step before the state is read).
    pub settle: Tally,
}

/// `F` with instruction tallies; ticks are converted with `instructions_per_tick`.
pub struct Timed<F> {
    inner: F,
    instructions_per_tick: u64,
    /// The tallies so far.
    pub tallies: FilterTallies,
    /// `horizontal_errors`, read (with the clock errors) for every GNSS prediction at the
    /// current estimate; with a held state step each read adds its share of it. A cell: the
    /// read takes `&self`.
    estimate_reads: Cell<Tally>,
}

impl<F> Timed<F> {
    /// Wraps `inner`.
    pub fn new(inner: F, instructions_per_tick: u64) -> Self {
        Self {
            inner,
            instructions_per_tick,
            tallies: FilterTallies::default(),
            estimate_reads: Cell::new(Tally::default()),
        }
    }

    /// Tally of the `horizontal_errors` reads.
    pub fn estimate_reads(&self) -> Tally {
        self.estimate_reads.get()
    }

    /// The wrapped filter.
    pub fn inner(&self) -> &F {
        &self.inner
    }

    fn time<R>(&mut self, call: impl FnOnce(&mut F) -> R) -> (R, u64) {
        let start = clock::ticks();
        let r = call(&mut self.inner);
        (
            r,
            clock::ticks().saturating_sub(start) * self.instructions_per_tick,
        )
    }

    fn update<const D: usize, T>(
        &mut self,
        which: fn(&mut FilterTallies) -> &mut Tally,
        call: impl FnOnce(&mut F) -> Result<Outcome<T, D>, FilterError>,
    ) -> Result<Outcome<T, D>, FilterError> {
        let (r, n) = self.time(call);
        match &r {
            Ok(o) if o.accepted => which(&mut self.tallies).add(n),
            _ => self.tallies.rejected.add(n),
        }
        r
    }
}

impl<F: ErrorStateFilter> ErrorStateFilter for Timed<F> {
    type Real = F::Real;
    type Inputs = F::Inputs;
    const N_STATES: usize = F::N_STATES;
    const STATE_NAMES: &'static [&'static str] = F::STATE_NAMES;

    fn predict(&mut self, inputs: &Self::Inputs, dt: Self::Real) -> Result<(), FilterError> {
        let (r, n) = self.time(|f| f.predict(inputs, dt));
        self.tallies.predict.add(n);
        r
    }
    fn state(&self, i: usize) -> Option<Self::Real> {
        self.inner.state(i)
    }
    fn covariance(&self, i: usize, j: usize) -> Option<Self::Real> {
        self.inner.covariance(i, j)
    }
    fn reset_state(&mut self) {
        self.inner.reset_state();
    }
    fn settle_state(&mut self) {
        let ((), n) = self.time(|f| f.settle_state());
        self.tallies.settle.add(n);
    }
}

impl<F: InsErrorFilter> InsErrorFilter for Timed<F> {
    fn ins_correction(&self) -> Correction<Self::Real> {
        self.inner.ins_correction()
    }
    fn reset_ins_errors(&mut self) {
        self.inner.reset_ins_errors();
    }
    fn horizontal_errors(&self) -> [Self::Real; 4] {
        let start = clock::ticks();
        let errors = self.inner.horizontal_errors();
        let n = clock::ticks().saturating_sub(start) * self.instructions_per_tick;
        let mut reads = self.estimate_reads.get();
        reads.add(n);
        self.estimate_reads.set(reads);
        errors
    }
}

impl<F: GnssFilter> GnssFilter for Timed<F> {
    fn update_pseudorange(
        &mut self,
        inputs: &Self::Inputs,
        r_sat: [Self::Real; 3],
        innovation: Self::Real,
    ) -> Result<Outcome<Self::Real, 1>, FilterError> {
        self.update(
            |t| &mut t.pseudorange,
            |f| f.update_pseudorange(inputs, r_sat, innovation),
        )
    }
    fn update_pseudorange_rate(
        &mut self,
        inputs: &Self::Inputs,
        r_sat: [Self::Real; 3],
        v_sat: [Self::Real; 3],
        innovation: Self::Real,
    ) -> Result<Outcome<Self::Real, 1>, FilterError> {
        self.update(
            |t| &mut t.pseudorange_rate,
            |f| f.update_pseudorange_rate(inputs, r_sat, v_sat, innovation),
        )
    }
    fn clock_errors(&self) -> (Self::Real, Self::Real) {
        self.inner.clock_errors()
    }
    fn reset_clock_errors(&mut self) {
        self.inner.reset_clock_errors();
    }
}

impl<F: LandmarkFilter> LandmarkFilter for Timed<F> {
    const SLOTS: usize = F::SLOTS;

    fn update_landmark(
        &mut self,
        slot: usize,
        inputs: &Self::Inputs,
        p_ref: [Self::Real; 3],
        z: [Self::Real; 2],
    ) -> Result<Outcome<Self::Real, 2>, FilterError> {
        self.update(
            |t| &mut t.landmark,
            |f| f.update_landmark(slot, inputs, p_ref, z),
        )
    }
    fn init_landmark_map_building(
        &mut self,
        slot: usize,
        inputs: &Self::Inputs,
        z: [Self::Real; 2],
        h_ground: Self::Real,
        slope: [Self::Real; 2],
    ) -> Result<(), FilterError> {
        let (r, n) = self.time(|f| f.init_landmark_map_building(slot, inputs, z, h_ground, slope));
        self.tallies.landmark_init.add(n);
        r
    }
    fn init_landmark_map_based(
        &mut self,
        slot: usize,
        sigma_map: Self::Real,
    ) -> Result<(), FilterError> {
        self.inner.init_landmark_map_based(slot, sigma_map)
    }
    fn drop_landmark(&mut self, slot: usize) -> Result<(), FilterError> {
        self.inner.drop_landmark(slot)
    }
}
