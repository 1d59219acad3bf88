//! Named boundary groups (`geometry.groups`): the rules for their names and the checks of a request's groups.
//!
//! A group names input edges of one loop; the writers turn it into sets that an analysis deck refers to by name
//! (`*NSET`, `*ELSET`, `*SURFACE <name>_surf` in the `inp` deck, a physical curve in the MSH file). Abaqus and
//! CalculiX compare set names without case, so every rule here does too:
//! - a name is an Abaqus label: an ASCII letter, then ASCII letters, digits or `_`, at most `MAX_NAME_CHARS`
//!   characters (Abaqus allows 80; `_surf` must still fit);
//! - it must not be one of the writers' own names (`is_builtin`): `all`, `surface` (the MSH surface), `outer`,
//!   `outer_surf`, and anything starting with `hole_`, `feature_` or `corner_` followed by a digit (the loops',
//!   features' and corners' sets and their surfaces, for any count, so that a name valid for one drawing stays
//!   valid for the next);
//! - names are unique, and no name is another group's surface name (`top` and `top_surf` would give a set and a
//!   surface of one name).
//!
//! DXF layers become groups through `layer_group_names`, which makes any layer name valid and unique in a
//! documented, deterministic way.
//!
//! Invariant of a request that passed `check_polygon_groups`: every group's loop exists, its edge list is
//! non-empty and every edge index is below that loop's vertex count (a repeated closing point not counted).

use super::types::{BoundaryGroup, Pt};
use crate::problem::{Problem, ProblemKind, Result};

/// The longest group name: Abaqus labels may have 80 characters, and `<name>_surf` must be one.
pub const MAX_NAME_CHARS: usize = 70;
/// Located reasons listed in one problem at most.
const MAX_REASONS: usize = 20;

/// A name the writers use themselves (compared without case).
pub fn is_builtin(name: &str) -> bool {
    let n = name.to_ascii_lowercase();
    if matches!(n.as_str(), "all" | "surface" | "outer" | "outer_surf") {
        return true;
    }
    ["hole_", "feature_", "corner_"].iter().any(|p| {
        n.strip_prefix(p)
            .is_some_and(|rest| rest.starts_with(|c: char| c.is_ascii_digit()))
    })
}

/// Why `name` is not a valid Abaqus label (None: it is one).
fn label_problem(name: &str) -> Option<String> {
    let rule = format!(
        "a group name is an Abaqus set name: a letter, then letters, digits or '_', at most {MAX_NAME_CHARS} \
         characters"
    );
    if name.is_empty() {
        return Some(format!("the name is empty; {rule}"));
    }
    if name.chars().count() > MAX_NAME_CHARS {
        return Some(format!(
            "the name has {} characters; {rule}",
            name.chars().count()
        ));
    }
    if !name.starts_with(|c: char| c.is_ascii_alphabetic()) {
        return Some(format!("'{name}' does not start with a letter; {rule}"));
    }
    if let Some(c) = name
        .chars()
        .find(|&c| !(c.is_ascii_alphanumeric() || c == '_'))
    {
        return Some(format!("'{name}' holds {c:?}; {rule}"));
    }
    None
}

/// Whether `name` clashes with one of `taken` (case-insensitive): the same name, or one is the other's surface
/// name (`<name>_surf`).
fn clash<'t>(name: &str, taken: impl IntoIterator<Item = &'t str>) -> Option<&'t str> {
    let n = name.to_ascii_lowercase();
    taken.into_iter().find(|t| {
        let t2 = t.to_ascii_lowercase();
        t2 == n || format!("{t2}_surf") == n || format!("{n}_surf") == t2
    })
}

/// The vertex count of a loop as the request lists it, a repeated closing point dropped.
fn loop_len(pts: &[Pt]) -> usize {
    if pts.len() >= 2 && pts[0] == pts[pts.len() - 1] {
        pts.len() - 1
    } else {
        pts.len()
    }
}

/// Checks a polygon request's groups against its loops (outer = loop 0, hole k = loop k): every problem found,
/// each at its field (`/geometry/groups/i/name`, `/loop`, `/edges`, `/edges/j`).
pub fn check_polygon_groups(
    groups: &[BoundaryGroup],
    outer: &[Pt],
    holes: &[Vec<Pt>],
) -> Result<()> {
    let sizes: Vec<usize> = std::iter::once(loop_len(outer))
        .chain(holes.iter().map(|h| loop_len(h)))
        .collect();
    let mut reasons: Vec<(String, String)> = Vec::new();
    for (i, g) in groups.iter().enumerate() {
        let at = format!("/geometry/groups/{i}");
        if let Some(why) = label_problem(&g.name) {
            reasons.push((format!("{at}/name"), why));
        } else if is_builtin(&g.name) {
            reasons.push((
                format!("{at}/name"),
                format!(
                    "'{}' is a name the writers use themselves (all, surface, outer, outer_surf, hole_<n>…, \
                     feature_<n>…, corner_<n>…; compared without case)",
                    g.name
                ),
            ));
        } else if let Some(j) = groups[..i]
            .iter()
            .position(|o| clash(&g.name, [o.name.as_str()]).is_some())
        {
            reasons.push((
                format!("{at}/name"),
                format!(
                    "'{}' clashes with the name '{}' of group {j} (set names are compared without case, and \
                     '<name>_surf' is a group's surface)",
                    g.name, groups[j].name
                ),
            ));
        }
        let Some(&n) = sizes.get(g.loop_index) else {
            reasons.push((
                format!("{at}/loop"),
                format!(
                    "loop {} does not exist: 0 is the outer loop, 1 to {} the holes",
                    g.loop_index,
                    holes.len()
                ),
            ));
            continue;
        };
        if g.edges.is_empty() {
            reasons.push((
                format!("{at}/edges"),
                "a group needs at least one edge".into(),
            ));
        }
        for (j, &e) in g.edges.iter().enumerate() {
            if e >= n {
                reasons.push((
                    format!("{at}/edges/{j}"),
                    format!(
                        "edge {e} is out of range: loop {} has {n} edges, 0 to {} (edge e joins vertex e to e + 1)",
                        g.loop_index,
                        n.saturating_sub(1)
                    ),
                ));
            }
        }
    }
    let mut it = reasons.into_iter();
    let Some((p, r)) = it.next() else {
        return Ok(());
    };
    let mut problem = Problem::at(ProblemKind::InvalidGroups, p, r);
    for (p, r) in it.take(MAX_REASONS - 1) {
        problem = problem.with_error(p, r);
    }
    if problem.errors.len() > 1 {
        problem.detail = format!(
            "{} problems in geometry.groups, the first: {}",
            problem.errors.len(),
            problem.detail
        );
    }
    Err(problem)
}

/// The group names of DXF layers, parallel to `layers` (distinct layer names): each character other than an ASCII
/// letter, digit or `_` becomes `_`; a name that then does not start with a letter, or is a built-in name
/// (`is_builtin`), gets `L_` in front; it is cut to `MAX_NAME_CHARS` characters. Layers are then named in the
/// order of their original names (byte order): a name that clashes with an earlier one (the same without case,
/// or its `_surf`) gets `_2`, `_3`, … (the first free one, the base cut to make room).
pub fn layer_group_names(layers: &[String]) -> Vec<String> {
    let base = |layer: &str| -> String {
        let mut s: String = layer
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if !s.starts_with(|c: char| c.is_ascii_alphabetic()) || is_builtin(&s) {
            s.insert_str(0, "L_");
        }
        s.chars().take(MAX_NAME_CHARS).collect()
    };
    let mut order: Vec<usize> = (0..layers.len()).collect();
    order.sort_by(|&a, &b| layers[a].cmp(&layers[b]));
    let mut names = vec![String::new(); layers.len()];
    let mut taken: Vec<String> = Vec::new();
    for i in order {
        let b = base(&layers[i]);
        let mut name = b.clone();
        let mut k = 2usize;
        while clash(&name, taken.iter().map(String::as_str)).is_some() {
            let suffix = format!("_{k}");
            let keep = MAX_NAME_CHARS.saturating_sub(suffix.len());
            name = b.chars().take(keep).collect::<String>() + &suffix;
            k += 1;
        }
        taken.push(name.clone());
        names[i] = name;
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    fn group(name: &str, loop_index: usize, edges: &[usize]) -> BoundaryGroup {
        BoundaryGroup {
            name: name.into(),
            loop_index,
            edges: edges.to_vec(),
        }
    }

    #[test]
    fn builtin_names() {
        for n in [
            "all",
            "ALL",
            "surface",
            "outer",
            "Outer_Surf",
            "hole_1",
            "hole_12_surf",
            "feature_3_left_surf",
            "CORNER_7",
        ] {
            assert!(is_builtin(n), "{n}");
        }
        for n in ["top", "hole", "hole_a", "outer_edge", "features", "corner"] {
            assert!(!is_builtin(n), "{n}");
        }
    }

    #[test]
    fn labels() {
        assert!(label_problem("top_2").is_none());
        assert!(label_problem("").is_some());
        assert!(label_problem("2top")
            .unwrap()
            .contains("start with a letter"));
        assert!(label_problem("_top").is_some());
        assert!(label_problem("top edge").unwrap().contains("' '"));
        assert!(label_problem("größe").is_some());
        assert!(label_problem(&"a".repeat(70)).is_none());
        assert!(label_problem(&"a".repeat(71)).unwrap().contains("71"));
    }

    #[test]
    fn every_problem_at_its_field() {
        let outer = [[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [0.0, 1.0], [0.0, 0.0]];
        let holes = vec![vec![[1.0, 0.2], [2.0, 0.2], [2.0, 0.8]]];
        assert!(check_polygon_groups(
            &[group("top", 0, &[2]), group("b", 1, &[0, 2])],
            &outer,
            &holes
        )
        .is_ok());
        let bad = [
            group("top", 0, &[2]),
            group("TOP", 0, &[1]),
            group("top_surf", 0, &[1]),
            group("x", 2, &[0]),
            group("y", 0, &[]),
            group("z", 0, &[0, 4]),
            group("hole_1", 1, &[3]),
        ];
        let p = check_polygon_groups(&bad, &outer, &holes).unwrap_err();
        assert_eq!(p.kind, ProblemKind::InvalidGroups);
        let got: Vec<&str> = p.errors.iter().map(|e| e.pointer.as_str()).collect();
        assert_eq!(
            got,
            [
                "/geometry/groups/1/name",
                "/geometry/groups/2/name",
                "/geometry/groups/3/loop",
                "/geometry/groups/4/edges",
                "/geometry/groups/5/edges/1",
                "/geometry/groups/6/name",
                "/geometry/groups/6/edges/0",
            ]
        );
        assert!(p.detail.starts_with("7 problems in geometry.groups"));
    }

    #[test]
    fn layer_names_are_valid_unique_and_deterministic() {
        let layers: Vec<String> = [
            "0", "TOP", "top", "a b", "a-b", "OUTER", "Hole_1", "x_surf", "x",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let names = layer_group_names(&layers);
        assert_eq!(
            names,
            ["L_0", "TOP", "top_2", "a_b", "a_b_2", "L_OUTER", "L_Hole_1", "x_surf_2", "x"]
        );
        let long = vec!["é".repeat(80), "é".repeat(81)];
        let n = layer_group_names(&long);
        assert_eq!(n[0], "L_".to_string() + &"_".repeat(68));
        assert_eq!(n[1], "L_".to_string() + &"_".repeat(66) + "_2");
        for n in names.iter().chain(&n) {
            assert!(label_problem(n).is_none() && !is_builtin(n), "{n}");
        }
    }
}
