//! Replays a trajectory's recorded inputs through culdesac's own fuzzy
//! controller: the reference that `scripts/fll_check.py` compares an
//! exported FLL file with (issue 16; docs/PAPER.md, "Exporting to FLL").
//!
//! ```sh
//! cargo run --release --example flc_replay -- FUZZY_PARAMS.json < trajectory.ndjson
//! ```
//!
//! `FUZZY_PARAMS.json` is a controller's `params.fuzzy` object. Each NDJSON
//! sample (the trajectory's `grades` and `target_angle`) gives one line
//! `{"index", "steer", "speed", "fll_exact"}`: `steer` and `speed` as
//! [`Flc::infer`] computes them from the recorded (rounded) inputs, at full
//! precision; `fll_exact` says whether an FLL engine, which has no memory
//! and no tie-break, computes the same function there — false inside the
//! target-side hysteresis band and where rule 9 fires with its tie-break on.

use std::io::{BufRead, Write};

use culdesac::fuzzy::{Flc, FuzzyParams, Grades};
use culdesac::geometry::PI;

#[derive(serde::Deserialize)]
struct Recorded {
    grades: Grades,
    target_angle: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: flc_replay FUZZY_PARAMS.json < trajectory.ndjson")?;
    let params: FuzzyParams = serde_json::from_str(&std::fs::read_to_string(&path)?)?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for (index, line) in std::io::stdin().lock().lines().enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let sample: Recorded = serde_json::from_str(&line)?;
        let u = sample.target_angle;
        // A fresh controller each sample: no target-side memory, as in FLL.
        let mut flc = Flc::new(params);
        let result = flc.infer(u, &sample.grades);
        let in_band = u.abs() > PI - params.side_hysteresis;
        let rule_9 =
            params.front_tiebreak && u.abs() < params.target_saturation && sample.grades.f > 0.0;
        let line = serde_json::json!({
            "index": index,
            "steer": result.steer,
            "speed": result.speed,
            "fll_exact": !in_band && !rule_9,
        });
        writeln!(out, "{line}")?;
    }
    Ok(())
}
