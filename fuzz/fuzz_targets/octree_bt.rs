//! OctoMap `.bt` import (`gazegrasp_core::octree::read_bt`) on arbitrary
//! bytes, into a small fixed node pool.
//!
//! Oracles: no panic; on an error the tree is left empty (as documented);
//! an accepted file gives leaves holding only the clamping bounds; written
//! back with `write_bt` and read again it describes the same voxels (every
//! leaf of either tree has the same class in the other, and the voxel counts
//! per class agree), its resolution is the same to the six digits the
//! header keeps, and `write_bt` of that second tree gives the same bytes
//! (write ∘ read is a fixed point).
#![no_main]

use gazegrasp_core::octree::key::Key;
use gazegrasp_core::octree::{Node, Occupancy, Octree, OctreeConfig, read_bt, write_bt};
use libfuzzer_sys::fuzz_target;

/// Node pool: small, so the fuzzer also reaches `OutOfNodes`.
const POOL: usize = 4096;

type Tree = Octree<Vec<Node>>;

fn tree() -> Tree {
    Octree::new(vec![Node::EMPTY; POOL], OctreeConfig::new(0.05)).expect("valid config")
}

fn write(t: &Tree) -> Vec<u8> {
    let mut out = Vec::new();
    write_bt(t, |b: &[u8]| {
        out.extend_from_slice(b);
        Ok::<(), ()>(())
    })
    .expect("writing to a Vec");
    out
}

fn class(t: &Tree, l: f32) -> Occupancy {
    if l >= t.log_odds_model().occupied {
        Occupancy::Occupied
    } else {
        Occupancy::Free
    }
}

/// Voxels known free and occupied.
fn counts(t: &Tree) -> (u128, u128) {
    let (mut free, mut occ) = (0u128, 0u128);
    for l in t.leaves() {
        match class(t, l.log_odds) {
            Occupancy::Occupied => occ += u128::from(l.voxel_count()),
            _ => free += u128::from(l.voxel_count()),
        }
    }
    (free, occ)
}

fn same_classes(a: &Tree, b: &Tree) {
    for l in a.leaves() {
        assert_eq!(
            b.occupancy(l.key),
            class(a, l.log_odds),
            "leaf {l:?} differs after the round trip"
        );
    }
}

fuzz_target!(|data: &[u8]| {
    let mut t1 = tree();
    // Something in the tree beforehand, to check that a failed read empties it.
    let _ = t1.integrate(Key::new(32768, 32768, 32768), true);
    let h = match read_bt(&mut t1, data) {
        Ok(h) => h,
        Err(e) => {
            assert!(t1.is_empty(), "tree not emptied after {e:?}");
            return;
        }
    };
    assert!(h.resolution > 0.0 && h.resolution.is_finite());
    assert!(h.data_offset <= data.len());
    let lo = *t1.log_odds_model();
    for l in t1.leaves() {
        assert!(
            l.log_odds == lo.min || l.log_odds == lo.max,
            "leaf {l:?} holds neither clamp bound"
        );
    }
    let bytes2 = write(&t1);
    let mut t2 = tree();
    let h2 = read_bt(&mut t2, &bytes2).unwrap_or_else(|e| {
        panic!(
            "our own output is refused: {e:?}\n{}",
            String::from_utf8_lossy(&bytes2)
        )
    });
    // `res` is written with six significant digits, as OctoMap does.
    let rel = (h2.resolution - h.resolution).abs() / h.resolution;
    assert!(
        rel <= 5e-6,
        "resolution {} became {}",
        h.resolution,
        h2.resolution
    );
    same_classes(&t1, &t2);
    same_classes(&t2, &t1);
    assert_eq!(counts(&t1), counts(&t2));
    assert_eq!(write(&t2), bytes2, "write(read(write(x))) != write(x)");
});
