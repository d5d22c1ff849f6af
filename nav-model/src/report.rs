//! Plain-text reports of a model: the state table, inputs, parameters and measurements that
//! `navsynth check` prints.

use std::fmt::Write;

use crate::model::Model;

/// The full report: state table, inputs, parameters, measurements.
pub fn summary(model: &Model) -> String {
    let mut s = String::new();
    let mut kinds: Vec<&str> = model.measurements.iter().map(|m| m.kind.as_str()).collect();
    kinds.dedup();
    let _ = writeln!(
        s,
        "model `{}`: {} error states, {} measurement functions of {} kinds",
        model.name,
        model.n_states(),
        model.measurements.len(),
        kinds.len()
    );
    if !model.doc.is_empty() {
        let _ = writeln!(s, "  {}", model.doc.lines().next().unwrap_or(""));
    }
    s.push('\n');
    s.push_str(&state_table(model));
    s.push('\n');
    let _ = writeln!(s, "inputs ({}):", model.inputs.len());
    for i in &model.inputs {
        let _ = writeln!(
            s,
            "  {:<12} {:<12} {:<10} {:<10} {}",
            i.name,
            i.shape.to_string(),
            i.unit,
            i.block,
            i.doc
        );
    }
    s.push('\n');
    let _ = writeln!(s, "parameters ({}):", model.parameters.len());
    for p in &model.parameters {
        let _ = writeln!(
            s,
            "  {:<18} {:>14.6e} SI   = {:<22} {}",
            p.name, p.value, p.written, p.source
        );
    }
    s.push('\n');
    let _ = writeln!(s, "noise inputs ({}):", model.noises.len());
    for n in &model.noises {
        let _ = writeln!(
            s,
            "  {:<18} {:<10} density {:.6e}",
            n.name,
            n.shape.to_string(),
            n.density
        );
    }
    s.push('\n');
    let _ = writeln!(s, "measurements ({}):", model.measurements.len());
    for m in &model.measurements {
        let gate = if m.gate.threshold.is_finite() {
            format!("gate chi2({}) <= {:.3}", m.gate.dof, m.gate.threshold)
        } else {
            "no gate".into()
        };
        let inputs: Vec<&str> = m.inputs.iter().map(|i| i.name.as_str()).collect();
        let _ = writeln!(
            s,
            "  {:<22} dim {}  sigma {:<24} {:<22} touches {} states; inputs: {}",
            m.name,
            m.h.len(),
            m.sigma
                .iter()
                .map(|v| format!("{v:.3e}"))
                .collect::<Vec<_>>()
                .join(", "),
            gate,
            m.states.len(),
            if inputs.is_empty() {
                "-".to_string()
            } else {
                inputs.join(", ")
            }
        );
    }
    if !model.slots.is_empty() {
        s.push('\n');
        for b in &model.slots {
            let _ = writeln!(
                s,
                "slots: block `{}` x {} {} slot(s), {} states each",
                b.block, b.count, b.slot, b.states_per_slot
            );
        }
    }
    s
}

/// The state table: index, name, unit, block, initial sigma.
pub fn state_table(model: &Model) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>5}  {:<12} {:<8} {:<12} {:>14}",
        "index", "state", "unit", "block", "initial sigma"
    );
    for st in &model.states {
        let block = match st.slot {
            Some(k) => format!("{}[{k}]", st.block),
            None => st.block.clone(),
        };
        let _ = writeln!(
            s,
            "{:>5}  {:<12} {:<8} {:<12} {:>14.6e}",
            st.index, st.name, st.unit, block, st.sigma
        );
    }
    s
}
