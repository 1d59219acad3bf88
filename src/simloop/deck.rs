//! The user's analysis deck, made ready for one iteration of the loop.
//!
//! The deck is CalculiX / Abaqus input that `*INCLUDE`s `mesh.inp` (the mesh this loop writes beside it) and
//! refers to the mesh's sets by name. Preparing it:
//! - checks that it includes `mesh.inp`, and that its own `*NODE` / `*ELEMENT` numbers stay clear of the mesh's
//!   (the mesh numbers from 1; a deck's bodies start at `OWN_IDS_FROM`), since a collision would silently merge
//!   a plate into the section;
//! - rewrites every other relative `*INCLUDE` to an absolute path from the deck's directory, because the solver
//!   runs in the iteration's directory;
//! - adds `*NODE PRINT, NSET=all` / `U` before every `*END STEP`: the `.dat` file then holds the mesh's nodal
//!   displacements once per converged increment, which is what the loop judges and re-meshes from;
//! - sums the steps' time periods (the second value of each `*STATIC` data line, 1 when absent), the total
//!   time that means "full load".

use std::path::Path;

/// Node and element numbers a deck's own bodies must use at least (the README's deck guide says so).
pub const OWN_IDS_FROM: u64 = 1_000_001;

/// The file name of the mesh deck the analysis deck includes.
pub const MESH_INCLUDE: &str = "mesh.inp";

/// A deck ready to run in an iteration's directory.
#[derive(Debug, Clone)]
pub struct PreparedDeck {
    pub text: String,
    /// Sum of the steps' time periods: the total time at full load.
    pub total_time: f64,
    pub steps: usize,
}

/// Why a deck cannot run; the CLI's exit code 2.
#[derive(Debug, Clone, PartialEq)]
pub struct DeckError(pub String);

impl std::fmt::Display for DeckError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "analysis deck: {}", self.0)
    }
}

/// `*KEYWORD, A=b, ...` → (upper-case keyword, parameters with upper-case names); None for data and comments.
fn keyword(line: &str) -> Option<(String, Vec<(String, String)>)> {
    let t = line.trim_start();
    if !t.starts_with('*') || t.starts_with("**") {
        return None;
    }
    let mut parts = t[1..].split(',');
    let kw = parts.next().unwrap_or("").trim().to_ascii_uppercase();
    let params = parts
        .map(|p| {
            let mut kv = p.splitn(2, '=');
            let k = kv.next().unwrap_or("").trim().to_ascii_uppercase();
            let v = kv.next().unwrap_or("").trim().to_string();
            (k, v)
        })
        .collect();
    Some((kw, params))
}

fn param<'a>(params: &'a [(String, String)], name: &str) -> Option<&'a str> {
    params
        .iter()
        .find(|(k, _)| k == name)
        .map(|(_, v)| v.as_str())
}

/// Prepares `text` (the deck as the user wrote it, from directory `deck_dir`) for an iteration's directory.
pub fn prepare(text: &str, deck_dir: &Path) -> Result<PreparedDeck, DeckError> {
    let mut out = String::with_capacity(text.len() + 256);
    let mut includes_mesh = false;
    let mut total_time = 0.0;
    let mut steps = 0;
    // the keyword whose data lines follow
    let mut block = String::new();
    for (no, line) in text.lines().enumerate() {
        let at = no + 1;
        if let Some((kw, params)) = keyword(line) {
            block.clone_from(&kw);
            match kw.as_str() {
                "INCLUDE" => {
                    let input = param(&params, "INPUT").unwrap_or("");
                    if input == MESH_INCLUDE {
                        includes_mesh = true;
                    } else if !input.is_empty() && Path::new(input).is_relative() {
                        let abs = deck_dir.join(input);
                        out.push_str(&format!("*INCLUDE, INPUT={}\n", abs.display()));
                        continue;
                    }
                }
                "STEP" => {
                    steps += 1;
                }
                "STATIC" => {
                    // a period of 1 unless the data line says otherwise (read below)
                    total_time += 1.0;
                }
                "END STEP" => {
                    out.push_str("** added by quadmesh loop: the mesh's displacements per converged increment\n");
                    out.push_str("*NODE PRINT, NSET=all\nU\n");
                }
                _ => {}
            }
        } else if !line.trim_start().starts_with("**") && !line.trim().is_empty() {
            let first = line.split(',').next().unwrap_or("").trim();
            match block.as_str() {
                "NODE" | "ELEMENT" => {
                    if let Ok(id) = first.parse::<u64>() {
                        if id < OWN_IDS_FROM {
                            return Err(DeckError(format!(
                                "line {at}: {} {id} is below {OWN_IDS_FROM}; the mesh numbers its nodes and \
                                 elements from 1, so the deck's own bodies must start at {OWN_IDS_FROM}",
                                if block == "NODE" { "node" } else { "element" }
                            )));
                        }
                    }
                }
                "STATIC" => {
                    // the data line `dt0, period, min, max`: replace the assumed period of 1
                    if let Some(p) = line
                        .split(',')
                        .nth(1)
                        .and_then(|v| v.trim().parse::<f64>().ok())
                    {
                        if !(p.is_finite() && p > 0.0) {
                            return Err(DeckError(format!(
                                "line {at}: *STATIC time period {p} is not positive"
                            )));
                        }
                        total_time += p - 1.0;
                    }
                    // one data line only
                    block.clear();
                }
                _ => {}
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    if !includes_mesh {
        return Err(DeckError(format!(
            "it must contain `*INCLUDE, INPUT={MESH_INCLUDE}` (the mesh the loop writes beside it)"
        )));
    }
    if steps == 0 || total_time <= 0.0 {
        return Err(DeckError(
            "it has no *STEP with *STATIC: the loop follows a static (NLGEOM) analysis".into(),
        ));
    }
    Ok(PreparedDeck {
        text: out,
        total_time,
        steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DECK: &str =
        "*INCLUDE, INPUT=mesh.inp\n*INCLUDE, INPUT=plates.inp\n*NODE\n1000001, 0., 0.\n\
        *STEP, NLGEOM\n*STATIC\n0.1, 2., 1e-6, 0.1\n*END STEP\n*Step\n*Static\n*End Step\n";

    #[test]
    fn periods_sum_includes_resolve_and_a_print_precedes_each_end_step() {
        let d = prepare(DECK, Path::new("/cases/seal")).expect("deck");
        assert_eq!(d.steps, 2);
        assert!((d.total_time - 3.0).abs() < 1e-12, "{}", d.total_time);
        assert!(d.text.contains("*INCLUDE, INPUT=/cases/seal/plates.inp\n"));
        assert!(d.text.contains("*INCLUDE, INPUT=mesh.inp\n"));
        assert_eq!(
            d.text
                .matches("*NODE PRINT, NSET=all\nU\n*END STEP")
                .count(),
            1
        );
        assert_eq!(
            d.text
                .matches("*NODE PRINT, NSET=all\nU\n*End Step")
                .count(),
            1
        );
    }

    #[test]
    fn a_deck_without_the_mesh_or_with_colliding_ids_is_refused() {
        let no_mesh = DECK.replace("*INCLUDE, INPUT=mesh.inp\n", "");
        assert!(prepare(&no_mesh, Path::new("."))
            .unwrap_err()
            .0
            .contains("mesh.inp"));
        let low = DECK.replace("1000001, 0., 0.", "12, 0., 0.");
        let e = prepare(&low, Path::new(".")).unwrap_err().0;
        assert!(e.contains("line 4") && e.contains("node 12"), "{e}");
        let bad = DECK.replace("0.1, 2., 1e-6", "0.1, -2., 1e-6");
        assert!(prepare(&bad, Path::new("."))
            .unwrap_err()
            .0
            .contains("not positive"));
    }
}
