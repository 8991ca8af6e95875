//! Static memory planning: lifetimes to offsets by deterministic best-fit,
//! and the lower bound (max bytes simultaneously live).

/// A buffer to place: size, alignment and inclusive live range (in jobs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Item {
    pub bytes: u64,
    pub align: u64,
    pub first: u32,
    pub last: u32,
}

/// Max over time of the bytes live at once.
pub fn lower_bound(items: &[Item]) -> u64 {
    let mut ev: Vec<(u32, i8, u64)> = Vec::with_capacity(items.len() * 2);
    for it in items {
        ev.push((it.first, 0, it.bytes));
        ev.push((it.last, 1, it.bytes));
    }
    // At equal time, allocations (0) before frees (1): ranges are inclusive.
    ev.sort();
    let (mut cur, mut max) = (0u64, 0u64);
    for (_, kind, b) in ev {
        if kind == 0 {
            cur += b;
            max = max.max(cur);
        } else {
            cur -= b;
        }
    }
    max
}

/// Offsets for `items`: sorted by size (desc), then start, then index; each
/// placed at the lowest aligned address where it overlaps no placed item that
/// is live at the same time. Returns offsets in input order and the peak.
pub fn assign_offsets(items: &[Item]) -> (Vec<u64>, u64) {
    let mut order: Vec<usize> = (0..items.len()).collect();
    order.sort_by(|&a, &b| {
        items[b]
            .bytes
            .cmp(&items[a].bytes)
            .then(items[a].first.cmp(&items[b].first))
            .then(a.cmp(&b))
    });
    let mut offsets = vec![0u64; items.len()];
    let mut placed: Vec<usize> = Vec::with_capacity(items.len());
    let mut peak = 0u64;
    for &i in &order {
        let it = items[i];
        let align = it.align.max(1);
        // Address ranges of conflicting (time-overlapping) placed items, by offset.
        let mut busy: Vec<(u64, u64)> = placed
            .iter()
            .filter(|&&j| items[j].first <= it.last && it.first <= items[j].last)
            .map(|&j| (offsets[j], offsets[j] + items[j].bytes))
            .collect();
        busy.sort_unstable();
        let mut at = 0u64;
        for (s, e) in busy {
            if at + it.bytes <= s {
                break;
            }
            if e > at {
                at = e.div_ceil(align) * align;
            }
        }
        offsets[i] = at;
        peak = peak.max(at + it.bytes);
        placed.push(i);
    }
    (offsets, peak)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn offsets_never_overlap_while_live(raw in proptest::collection::vec((1u64..5000, 0u32..40, 0u32..15, 0u32..3), 1..60)) {
            let items: Vec<Item> = raw.iter().map(|&(b, s, l, a)| Item { bytes: b, align: 1 << (a * 2), first: s, last: s + l }).collect();
            let (off, peak) = assign_offsets(&items);
            let lb = lower_bound(&items);
            prop_assert!(peak >= lb);
            for (i, a) in items.iter().enumerate() {
                prop_assert_eq!(off[i] % a.align, 0);
                prop_assert!(off[i] + a.bytes <= peak);
                for (j, b) in items.iter().enumerate().skip(i + 1) {
                    let time = a.first <= b.last && b.first <= a.last;
                    let addr = off[i] < off[j] + b.bytes && off[j] < off[i] + a.bytes;
                    prop_assert!(!(time && addr), "items {} and {} overlap", i, j);
                }
            }
        }
    }

    #[test]
    fn disjoint_lifetimes_share_memory_and_bound_is_tight() {
        let items = [
            Item {
                bytes: 100,
                align: 4,
                first: 0,
                last: 1,
            },
            Item {
                bytes: 100,
                align: 4,
                first: 2,
                last: 3,
            },
            Item {
                bytes: 50,
                align: 4,
                first: 1,
                last: 2,
            },
        ];
        let (off, peak) = assign_offsets(&items);
        assert_eq!(lower_bound(&items), 150);
        assert_eq!(peak, 150);
        assert_eq!(off[0], off[1]);
    }
}
