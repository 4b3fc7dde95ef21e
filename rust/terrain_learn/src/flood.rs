//! Connected runs of equal keys over a grid, by depth-first flood fill: where to paint next
//! pools flagged blocks into regions ([`crate::suggest`]), the self-check splits stroke masks
//! into strokes ([`crate::self_check`]).

/// Every run of 4-connected (with `diagonal`, 8-connected) cells of a `width`-wide grid of `n`
/// cells that hold the same key, cells whose key is `None` left out: `(key, cells)`, runs in
/// the raster order of their first cell, each run's cells in the order the fill reached them
/// (its first cell first).
pub fn runs<K: PartialEq + Copy>(
    width: usize,
    n: usize,
    diagonal: bool,
    key: impl Fn(usize) -> Option<K>,
) -> Vec<(K, Vec<usize>)> {
    let height = n / width.max(1);
    let mut seen = vec![false; n];
    let mut out = Vec::new();
    for start in 0..n {
        let Some(k) = key(start).filter(|_| !seen[start]) else { continue };
        let (mut stack, mut members) = (vec![start], Vec::new());
        seen[start] = true;
        while let Some(i) = stack.pop() {
            members.push(i);
            let (x, y) = (i % width, i / width);
            let (left, right, up, down) = (x > 0, x + 1 < width, y > 0, y + 1 < height);
            let sides = [left.then(|| i - 1), right.then(|| i + 1), up.then(|| i - width), down.then(|| i + width)];
            let corners = [
                (diagonal && left && up).then(|| i - width - 1),
                (diagonal && right && up).then(|| i - width + 1),
                (diagonal && left && down).then(|| i + width - 1),
                (diagonal && right && down).then(|| i + width + 1),
            ];
            for q in sides.into_iter().chain(corners).flatten() {
                if !seen[q] && key(q) == Some(k) {
                    seen[q] = true;
                    stack.push(q);
                }
            }
        }
        out.push((k, members));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_of_one_key_four_or_eight_connected() {
        // 4×2: a diagonal pair of 1s, a 2 beside a 0 (left out).
        let grid = [1, 0, 2, 2, 0, 1, 0, 2];
        let key = |i: usize| (grid[i] != 0).then_some(grid[i]);
        assert_eq!(runs(4, 8, false, key), vec![(1, vec![0]), (2, vec![2, 3, 7]), (1, vec![5])]);
        // Depth first: the corner (7), pushed after the side (3), is reached before it.
        assert_eq!(runs(4, 8, true, key), vec![(1, vec![0, 5]), (2, vec![2, 7, 3])]);
    }
}
