//! Cells by vertex in compressed rows: for every vertex, the (cell, corner) pairs of the cells (triangles, quads)
//! that have it, in cell order. One counting pass and one filling pass, linear in the mesh, and one allocation per
//! array instead of one per vertex.

/// `items[start[v]..start[v + 1]]`: the (cell, corner) pairs at vertex v, cells in increasing order.
pub struct Incidence {
    pub start: Vec<u32>,
    pub items: Vec<(u32, u8)>,
}

impl Incidence {
    /// The cells of `n` vertices (every vertex index of `cells` below `n`).
    pub fn new<const K: usize>(cells: &[[u32; K]], n: usize) -> Self {
        let mut start = vec![0u32; n + 1];
        for cell in cells {
            for &v in cell {
                start[v as usize + 1] += 1;
            }
        }
        for v in 0..n {
            start[v + 1] += start[v];
        }
        let mut fill: Vec<u32> = start[..n].to_vec();
        let mut items = vec![(0u32, 0u8); start[n] as usize];
        for (c, cell) in cells.iter().enumerate() {
            for (i, &v) in cell.iter().enumerate() {
                items[fill[v as usize] as usize] = (c as u32, i as u8);
                fill[v as usize] += 1;
            }
        }
        Incidence { start, items }
    }

    /// The (cell, corner) pairs at v.
    pub fn at(&self, v: usize) -> &[(u32, u8)] {
        &self.items[self.start[v] as usize..self.start[v + 1] as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_corner_is_listed_once_at_its_vertex_in_cell_order() {
        let tris = [[0u32, 1, 2], [2, 1, 3], [3, 4, 2]];
        let inc = Incidence::new(&tris, 5);
        assert_eq!(inc.at(0), &[(0, 0)]);
        assert_eq!(inc.at(1), &[(0, 1), (1, 1)]);
        assert_eq!(inc.at(2), &[(0, 2), (1, 0), (2, 2)]);
        assert_eq!(inc.at(3), &[(1, 2), (2, 0)]);
        assert_eq!(inc.at(4), &[(2, 1)]);
        assert_eq!(inc.items.len(), 9);
    }
}
