//! The IR side of the numeric proofs: runs a filter function's program by the interpreter on a
//! dense state, inputs and outputs by the names of docs/filter-ir.md.

use std::collections::HashMap;

use nav_synth::structure::Pattern;
use nav_synth::FilterFunction;

use super::dense::DenseState;
use super::VarValues;

/// Parses `x<i>`.
pub fn state_index(name: &str) -> Option<usize> {
    name.strip_prefix('x')
        .filter(|r| r.bytes().all(|b| b.is_ascii_digit()))
        .and_then(|r| r.parse().ok())
}

/// Parses `P<i>_<j>`.
pub fn cov_index(name: &str) -> Option<(usize, usize)> {
    let (i, j) = name.strip_prefix('P')?.split_once('_')?;
    Some((i.parse().ok()?, j.parse().ok()?))
}

/// Runs one filter function on `state` with the other inputs from `extra` (by the names of
/// `docs/filter-ir.md`); returns the outputs by name. Panics on an input it cannot name, on a
/// covariance input with i > j or outside the structural pattern.
pub fn run_ir(
    func: &FilterFunction,
    pattern: &Pattern,
    state: &DenseState,
    extra: &VarValues,
) -> HashMap<String, f64> {
    let inputs: Vec<f64> = func
        .program
        .inputs
        .iter()
        .map(|input| {
            let name = input.name.as_str();
            if let Some(i) = state_index(name) {
                state.x[i]
            } else if let Some((i, j)) = cov_index(name) {
                assert!(
                    i <= j && pattern.get(i, j),
                    "{}: reads {name}, outside the upper pattern of P",
                    func.name
                );
                state.p[(i, j)]
            } else {
                *extra
                    .0
                    .get(name)
                    .unwrap_or_else(|| panic!("{}: no value for input `{name}`", func.name))
            }
        })
        .collect();
    let out = func
        .program
        .interpret(&inputs)
        .unwrap_or_else(|e| panic!("{}: {e}", func.name));
    func.program
        .outputs
        .iter()
        .map(|o| o.name.clone())
        .zip(out)
        .collect()
}

/// Applies `new.x<i>` / `new.P<i>_<j>` outputs to a copy of `state`; absent ones are unchanged.
pub fn apply_ir(
    func: &FilterFunction,
    state: &DenseState,
    outputs: &HashMap<String, f64>,
) -> DenseState {
    let mut s = state.clone();
    for (name, &v) in outputs {
        let Some(rest) = name.strip_prefix("new.") else {
            continue;
        };
        if let Some(i) = state_index(rest) {
            s.x[i] = v;
        } else if let Some((i, j)) = cov_index(rest) {
            assert!(i <= j, "{}: writes {name} below the diagonal", func.name);
            s.p[(i, j)] = v;
            s.p[(j, i)] = v;
        } else {
            panic!("{}: unknown output {name}", func.name);
        }
    }
    s
}
