//! The stackless BVH2 layout: accel's BVH2 re-laid in depth-first order with escape
//! indices (a "threaded" BVH, Thrane & Simonsen 2005). Traversal needs no stack: on a box
//! hit an inner node continues at the next node, a leaf tests its triangles; on a miss, and
//! after a leaf, it continues at the node's escape index (`THREAD_END` ends it). The order
//! is fixed (left child first), so there is no near-first ordering.
//!
//! Nodes reuse the 32-byte [`Bvh2Node`] layout with other meanings: `left_or_first` is the
//! escape index, `count` is `THREAD_INNER` for an inner node and `first << 5 | (n - 1)` for
//! a leaf of `n <= 32` triangles of `tris()` starting at `first` (a bigger leaf becomes a
//! chain of pieces with the same box).

use rayflow_accel::Bvh2Node;

pub const THREAD_END: u32 = u32::MAX;
pub const THREAD_INNER: u32 = u32::MAX;
/// Triangles of one leaf piece.
pub const PIECE: u32 = 32;

fn size(nodes: &[Bvh2Node], i: usize, sizes: &mut [u32]) -> u32 {
    let n = nodes[i];
    let s = if n.count != 0 {
        n.count.div_ceil(PIECE)
    } else {
        let c = n.left_or_first as usize;
        1 + size(nodes, c, sizes) + size(nodes, c + 1, sizes)
    };
    sizes[i] = s;
    s
}

fn emit(nodes: &[Bvh2Node], i: usize, escape: u32, sizes: &[u32], out: &mut Vec<Bvh2Node>) {
    let n = nodes[i];
    if n.count != 0 {
        let pieces = n.count.div_ceil(PIECE);
        for k in 0..pieces {
            let first = n.left_or_first + k * PIECE;
            let cnt = (n.count - k * PIECE).min(PIECE);
            let esc = if k + 1 == pieces {
                escape
            } else {
                out.len() as u32 + 1
            };
            out.push(Bvh2Node {
                min: n.min,
                left_or_first: esc,
                max: n.max,
                count: (first << 5) | (cnt - 1),
            });
        }
        return;
    }
    let c = n.left_or_first as usize;
    out.push(Bvh2Node {
        min: n.min,
        left_or_first: escape,
        max: n.max,
        count: THREAD_INNER,
    });
    let right_start = out.len() as u32 + sizes[c];
    emit(nodes, c, right_start, sizes, out);
    emit(nodes, c + 1, escape, sizes, out);
}

/// The threaded layout of a BVH2 (`nodes()[0]` the root). Errors when a leaf's first
/// triangle does not fit the 27 bits of the packed leaf word.
pub fn thread_bvh2(nodes: &[Bvh2Node]) -> Result<Vec<Bvh2Node>, String> {
    if let Some(n) = nodes
        .iter()
        .find(|n| n.count != 0 && (n.left_or_first as u64 + n.count as u64) >= (1 << 27))
    {
        return Err(format!(
            "the stackless BVH layout packs triangle indices in 27 bits; a leaf starts at {}",
            n.left_or_first
        ));
    }
    let mut sizes = vec![0u32; nodes.len()];
    let total = size(nodes, 0, &mut sizes);
    let mut out = Vec::with_capacity(total as usize);
    emit(nodes, 0, THREAD_END, &sizes, &mut out);
    debug_assert_eq!(out.len(), total as usize);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leaf(first: u32, count: u32) -> Bvh2Node {
        Bvh2Node {
            min: [0.0; 3],
            left_or_first: first,
            max: [1.0; 3],
            count,
        }
    }

    #[test]
    fn escapes_follow_depth_first_order() {
        // root -> (2, 3); 2 -> (4, 5) leaves; 3 leaf of 40 triangles (two pieces).
        let nodes = vec![
            Bvh2Node {
                left_or_first: 2,
                ..leaf(0, 0)
            },
            Bvh2Node::default(),
            Bvh2Node {
                left_or_first: 4,
                ..leaf(0, 0)
            },
            leaf(10, 40),
            leaf(0, 3),
            leaf(3, 7),
        ];
        let t = thread_bvh2(&nodes).unwrap();
        // Preorder: root, 2, 4, 5, 3a, 3b.
        assert_eq!(t.len(), 6);
        assert_eq!((t[0].count, t[0].left_or_first), (THREAD_INNER, THREAD_END));
        assert_eq!((t[1].count, t[1].left_or_first), (THREAD_INNER, 4)); // node 2 escapes to 3a
        assert_eq!((t[2].count, t[2].left_or_first), (2, 3)); // leaf 4: first 0, 3 tris
        assert_eq!((t[3].count, t[3].left_or_first), ((3 << 5) | 6, 4)); // leaf 5
        assert_eq!((t[4].count, t[4].left_or_first), ((10 << 5) | 31, 5)); // 3a: 32 tris
        assert_eq!(
            (t[5].count, t[5].left_or_first),
            ((42 << 5) | 7, THREAD_END)
        ); // 3b: 8 tris
    }
}
