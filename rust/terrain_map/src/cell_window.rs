//! Rectangles of a grid's cells, as nav2's layers pass update bounds: what changed in the
//! evidence since the map was last made ([`Changes`]), and what each cost-map layer may change
//! because of it (`crate::layers::CostLayer::bounds`). The map is then redone only there.

use terrain_core::grid_geometry::GridGeometry;

/// The cells `[x0, x1) × [y0, y1)` (columns × rows) of a grid; empty when either side is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellWindow {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl CellWindow {
    /// Every cell of `g`.
    pub fn whole(g: &GridGeometry) -> CellWindow {
        CellWindow { x0: 0, y0: 0, x1: g.width, y1: g.height }
    }

    /// Cell `i` (row-major) of `g` alone.
    pub fn cell(i: usize, g: &GridGeometry) -> CellWindow {
        let (x, y) = (i % g.width, i / g.width);
        CellWindow { x0: x, y0: y, x1: x + 1, y1: y + 1 }
    }

    pub fn is_empty(&self) -> bool {
        self.x0 >= self.x1 || self.y0 >= self.y1
    }

    /// The window with `cells` more on every side, clipped to `g`: where a layer that reads
    /// neighbours up to `cells` away may change what it decides.
    pub fn grown(&self, cells: usize, g: &GridGeometry) -> CellWindow {
        if self.is_empty() {
            return *self;
        }
        CellWindow {
            x0: self.x0.saturating_sub(cells),
            y0: self.y0.saturating_sub(cells),
            x1: (self.x1 + cells).min(g.width),
            y1: (self.y1 + cells).min(g.height),
        }
    }

    /// The smallest window holding both.
    pub fn union(&self, other: &CellWindow) -> CellWindow {
        match (self.is_empty(), other.is_empty()) {
            (true, _) => *other,
            (_, true) => *self,
            _ => CellWindow {
                x0: self.x0.min(other.x0),
                y0: self.y0.min(other.y0),
                x1: self.x1.max(other.x1),
                y1: self.y1.max(other.y1),
            },
        }
    }

    /// Where these cells are after the grid moved by (`dx`, `dy`) cells (cell (x, y) now holds
    /// what was at (x + dx, y + dy)), clipped to `g`; empty if they left it.
    pub fn moved(&self, (dx, dy): (i64, i64), g: &GridGeometry) -> CellWindow {
        let clip = |v: i64, n: usize| v.clamp(0, n as i64) as usize;
        CellWindow {
            x0: clip(self.x0 as i64 - dx, g.width),
            y0: clip(self.y0 as i64 - dy, g.height),
            x1: clip(self.x1 as i64 - dx, g.width),
            y1: clip(self.y1 as i64 - dy, g.height),
        }
    }

    /// The rows of `values` (one per cell of `g`, row-major) within the window, each its run of
    /// columns.
    pub fn rows_of<'a, T>(&self, values: &'a mut [T], g: &GridGeometry) -> impl Iterator<Item = (usize, &'a mut [T])> {
        let (x0, x1, w) = (self.x0, self.x1.max(self.x0), g.width);
        values
            .chunks_mut(w)
            .enumerate()
            .skip(self.y0)
            .take(self.y1.saturating_sub(self.y0))
            .map(move |(y, row)| (y, &mut row[x0..x1]))
    }
}

/// What changed in a grid since its map was last made: how far it moved (the map's kept costs
/// move with it first), and the windows of cells whose evidence changed, in the moved grid's
/// cells. A new grid has changed everywhere.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Changes {
    /// The grid's moves since, summed [cells]: cell (x, y) now holds what was at (x + dx, y + dy).
    pub shift: (i64, i64),
    /// The strips a move brought in or uncovered (a cell at the edge the old cells left from
    /// lost its neighbours there).
    pub moved: Vec<CellWindow>,
    /// The one window holding every cell whose evidence was added to (a frame's footprint).
    pub evidence: Option<CellWindow>,
}

impl Changes {
    /// Everything in `g` changed (a new grid).
    pub fn everything(g: &GridGeometry) -> Changes {
        Changes { shift: (0, 0), moved: vec![CellWindow::whole(g)], evidence: None }
    }

    /// Cell `i`'s evidence changed.
    pub fn touch(&mut self, i: usize, g: &GridGeometry) {
        let cell = CellWindow::cell(i, g);
        self.evidence = Some(self.evidence.map_or(cell, |w| w.union(&cell)));
    }

    /// The grid moved by (`dx`, `dy`) cells: what was marked moves with it, and the strips that
    /// came in (no evidence yet) and the edge the old cells left from are marked.
    pub fn record_move(&mut self, (dx, dy): (i64, i64), g: &GridGeometry) {
        self.shift = (self.shift.0 + dx, self.shift.1 + dy);
        for w in &mut self.moved {
            *w = w.moved((dx, dy), g);
        }
        self.evidence = self.evidence.map(|w| w.moved((dx, dy), g)).filter(|w| !w.is_empty());
        let (w, h) = (g.width as i64, g.height as i64);
        // Columns [a, b) (all rows) and rows [a, b) (all columns), clipped.
        let cols =
            |a: i64, b: i64| CellWindow { x0: a.clamp(0, w) as usize, y0: 0, x1: b.clamp(0, w) as usize, y1: g.height };
        let rows =
            |a: i64, b: i64| CellWindow { x0: 0, y0: a.clamp(0, h) as usize, x1: g.width, y1: b.clamp(0, h) as usize };
        // dx > 0: new columns at the right, the old ones left past column 0; dx < 0 the mirror.
        if dx > 0 {
            self.moved.extend([cols(w - dx, w), cols(0, 1)]);
        } else if dx < 0 {
            self.moved.extend([cols(0, -dx), cols(w - 1, w)]);
        }
        if dy > 0 {
            self.moved.extend([rows(h - dy, h), rows(0, 1)]);
        } else if dy < 0 {
            self.moved.extend([rows(0, -dy), rows(h - 1, h)]);
        }
        self.moved.retain(|w| !w.is_empty());
    }

    /// Every window marked.
    pub fn windows(&self) -> impl Iterator<Item = CellWindow> + '_ {
        self.moved.iter().copied().chain(self.evidence)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry(w: usize, h: usize) -> GridGeometry {
        GridGeometry { resolution_m: 0.1, width: w, height: h, origin_x_m: 0.0, origin_y_m: 0.0 }
    }

    #[test]
    fn windows_grow_move_and_join_within_the_grid() {
        let g = geometry(10, 6);
        let w = CellWindow { x0: 2, y0: 1, x1: 4, y1: 3 };
        assert_eq!(w.grown(3, &g), CellWindow { x0: 0, y0: 0, x1: 7, y1: 6 });
        assert_eq!(w.moved((1, -2), &g), CellWindow { x0: 1, y0: 3, x1: 3, y1: 5 });
        assert!(w.moved((5, 0), &g).is_empty());
        let far = CellWindow { x0: 8, y0: 5, x1: 9, y1: 6 };
        assert_eq!(w.union(&far), CellWindow { x0: 2, y0: 1, x1: 9, y1: 6 });
        let empty = CellWindow { x0: 3, y0: 3, x1: 3, y1: 9 };
        assert_eq!(empty.union(&w), w);
        let mut v: Vec<usize> = (0..60).collect();
        let got: Vec<(usize, Vec<usize>)> = w.rows_of(&mut v, &g).map(|(y, r)| (y, r.to_vec())).collect();
        assert_eq!(got, [(1, vec![12, 13]), (2, vec![22, 23])]);
    }

    #[test]
    fn a_move_marks_the_strips_in_and_the_edge_left() {
        let g = geometry(10, 6);
        let mut c = Changes::default();
        c.touch(23, &g);
        c.touch(45, &g);
        assert_eq!(c.evidence, Some(CellWindow { x0: 3, y0: 2, x1: 6, y1: 5 }));
        c.record_move((2, -1), &g);
        assert_eq!(c.shift, (2, -1));
        assert_eq!(c.evidence, Some(CellWindow { x0: 1, y0: 3, x1: 4, y1: 6 }));
        assert_eq!(
            c.moved,
            [
                CellWindow { x0: 8, y0: 0, x1: 10, y1: 6 },
                CellWindow { x0: 0, y0: 0, x1: 1, y1: 6 },
                CellWindow { x0: 0, y0: 0, x1: 10, y1: 1 },
                CellWindow { x0: 0, y0: 5, x1: 10, y1: 6 },
            ]
        );
        assert_eq!(c.windows().count(), 5);
    }
}
