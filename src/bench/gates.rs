//! Pass/fail gates on a bench run: the figures a run must reach, written as data, checked against every case's
//! figures after the report is printed. A gate that falls short is one line naming the gate, the figure measured
//! and the bound; the CLI prints those lines on stderr and exits 1, so CI fails on a regression of quality,
//! robustness or density instead of printing it.

/// The bounds a bench run must meet; `None` is no gate.
#[derive(Debug, Clone, Default)]
pub struct Gates {
    /// At least this many cases are valid quadcover meshes within `ON_BOUNDARY` h of the input boundary.
    pub min_valid: Option<usize>,
    /// The median over cases of the per-mesh min scaled Jacobian is at least this.
    pub min_median_sj: Option<f64>,
    /// The median over cases of the irregular vertices (interior and boundary) is at most this.
    pub max_median_irregular: Option<f64>,
    /// Every case without `options.sizes` has quads / (area / h²) within this closed range.
    pub density: Option<(f64, f64)>,
}

/// Boundary deviation (in h) under which a mesh is on the boundary: the README's validity threshold.
pub const ON_BOUNDARY: f64 = 0.05;

/// One case's figures, as the gates read them.
#[derive(Debug, Clone)]
pub struct CaseFigures {
    pub name: String,
    /// A quadcover mesh (no fallback) with no flat or inverted corner, within `ON_BOUNDARY` h of the boundary.
    pub valid: bool,
    pub min_sj: f64,
    pub irregular: f64,
    /// quads / (area / h²), with the area of the quads; NaN for a case with no mesh.
    pub density: f64,
    /// The request asks for local sizes, so its density is above 1 by design and the density gate skips it.
    pub graded: bool,
    /// `quality.max_edge_ratio` and `quality.min_edge_rel` (reported, not gated); NaN for a case with no mesh.
    pub max_edge_ratio: f64,
    pub min_edge_rel: f64,
}

impl Gates {
    pub fn is_empty(&self) -> bool {
        self.min_valid.is_none()
            && self.min_median_sj.is_none()
            && self.max_median_irregular.is_none()
            && self.density.is_none()
    }

    /// One line per gate that `cases` fail; empty when every gate holds.
    pub fn check(&self, cases: &[CaseFigures]) -> Vec<String> {
        let mut failed = Vec::new();
        let n = cases.len();
        if let Some(m) = self.min_valid {
            let ok = cases.iter().filter(|c| c.valid).count();
            if ok < m {
                let bad: Vec<&str> = cases
                    .iter()
                    .filter(|c| !c.valid)
                    .map(|c| c.name.as_str())
                    .collect();
                failed.push(format!(
                    "--min-valid {m}: {ok} / {n} valid quadcover meshes within {ON_BOUNDARY} h of the boundary (not: {})",
                    bad.join(", ")
                ));
            }
        }
        if let Some(s) = self.min_median_sj {
            let mut v: Vec<f64> = cases.iter().map(|c| c.min_sj).collect();
            let med = median(&mut v);
            // a NaN median (no case meshed) fails the gate
            if med.is_nan() || med < s {
                failed.push(format!(
                    "--min-median-sj {s}: the median min scaled Jacobian is {med:.4}"
                ));
            }
        }
        if let Some(m) = self.max_median_irregular {
            let mut v: Vec<f64> = cases.iter().map(|c| c.irregular).collect();
            let med = median(&mut v);
            if med.is_nan() || med > m {
                failed.push(format!(
                    "--max-median-irregular {m}: the median count of irregular vertices is {med}"
                ));
            }
        }
        if let Some((lo, hi)) = self.density {
            let out: Vec<String> = cases
                .iter()
                .filter(|c| !c.graded && !(lo..=hi).contains(&c.density))
                .map(|c| format!("{} {:.3}", c.name, c.density))
                .collect();
            if !out.is_empty() {
                failed.push(format!(
                    "--density {lo}..{hi}: {} of {n} cases outside ({})",
                    out.len(),
                    out.join(", ")
                ));
            }
        }
        failed
    }
}

/// The median (NaN for no value); sorts `v`.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// `LO..HI` (or `LO-HI`, `LO,HI`) as a closed range with LO ≤ HI.
pub fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let parts: Vec<&str> = if s.contains("..") {
        s.splitn(2, "..").collect()
    } else if s.contains(',') {
        s.splitn(2, ',').collect()
    } else {
        s.splitn(2, '-').collect()
    };
    let bad = || format!("'{s}' is not a range LO..HI");
    if parts.len() != 2 {
        return Err(bad());
    }
    let lo: f64 = parts[0].trim().parse().map_err(|_| bad())?;
    let hi: f64 = parts[1].trim().parse().map_err(|_| bad())?;
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return Err(bad());
    }
    Ok((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(name: &str, valid: bool, sj: f64, irr: f64, density: f64) -> CaseFigures {
        CaseFigures {
            name: name.into(),
            valid,
            min_sj: sj,
            irregular: irr,
            density,
            graded: false,
            max_edge_ratio: 1.0,
            min_edge_rel: 1.0,
        }
    }

    #[test]
    fn every_gate_fails_alone_and_names_its_figure() {
        let cases = vec![
            case("a", true, 0.9, 2.0, 1.0),
            case("b", true, 0.8, 6.0, 1.1),
            case("c", false, 0.5, 8.0, 1.5),
        ];
        let pass = Gates {
            min_valid: Some(2),
            min_median_sj: Some(0.8),
            max_median_irregular: Some(6.0),
            density: Some((0.75, 1.6)),
        };
        assert!(pass.check(&cases).is_empty());
        let f = Gates {
            min_valid: Some(3),
            ..Gates::default()
        }
        .check(&cases);
        assert_eq!(f.len(), 1);
        assert!(f[0].contains("2 / 3") && f[0].contains("not: c"), "{f:?}");
        let f = Gates {
            min_median_sj: Some(0.85),
            ..Gates::default()
        }
        .check(&cases);
        assert!(f.len() == 1 && f[0].contains("0.8000"), "{f:?}");
        let f = Gates {
            max_median_irregular: Some(5.0),
            ..Gates::default()
        }
        .check(&cases);
        assert!(f.len() == 1 && f[0].contains("is 6"), "{f:?}");
        let f = Gates {
            density: Some((0.75, 1.3)),
            ..Gates::default()
        }
        .check(&cases);
        assert!(f.len() == 1 && f[0].contains("c 1.500"), "{f:?}");
    }

    #[test]
    fn density_skips_graded_cases_and_fails_missing_meshes() {
        let mut g = case("g", true, 0.9, 0.0, 2.5);
        g.graded = true;
        let gates = Gates {
            density: Some((0.75, 1.3)),
            ..Gates::default()
        };
        assert!(gates.check(&[g]).is_empty());
        assert_eq!(
            gates
                .check(&[case("none", false, f64::NAN, 0.0, f64::NAN)])
                .len(),
            1
        );
        let empty = Gates {
            min_median_sj: Some(0.1),
            ..Gates::default()
        };
        assert_eq!(empty.check(&[]).len(), 1, "no case: the median gate fails");
    }

    #[test]
    fn ranges() {
        assert_eq!(parse_range("0.75..1.3"), Ok((0.75, 1.3)));
        assert_eq!(parse_range("0.75-1.3"), Ok((0.75, 1.3)));
        assert_eq!(parse_range("0.75,1.3"), Ok((0.75, 1.3)));
        assert!(parse_range("1.3..0.75").is_err());
        assert!(parse_range("x").is_err());
    }
}
