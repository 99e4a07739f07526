//! Const helpers to assemble a descriptor table from parts in a `static`:
//! `static OD: [ObjectDesc; 40] = od::sorted(od::concat(COMM, DRIVE));`

use super::{Access, DataType, DefaultValue, ObjectCode, ObjectDesc};

const FILLER: ObjectDesc = ObjectDesc {
    index: 0,
    sub: 0,
    name: "",
    object_code: ObjectCode::Var,
    object_name: "",
    data_type: DataType::Domain,
    access: Access::Const,
    pdo_mappable: false,
    default: DefaultValue::Bytes(&[]),
    low: None,
    high: None,
    capacity: 0,
};

/// `a` followed by `b`. `C` must equal `A + B` (checked at compile time in a `static`).
pub const fn concat<const A: usize, const B: usize, const C: usize>(
    a: [ObjectDesc; A],
    b: [ObjectDesc; B],
) -> [ObjectDesc; C] {
    assert!(
        A + B == C,
        "concat: output length must be the sum of the inputs"
    );
    let mut out = [FILLER; C];
    let mut i = 0;
    while i < A {
        out[i] = a[i];
        i += 1;
    }
    let mut j = 0;
    while j < B {
        out[A + j] = b[j];
        j += 1;
    }
    out
}

/// The table sorted by (index, sub-index), as [`super::ObjectDictionary::new`] requires.
pub const fn sorted<const N: usize>(mut t: [ObjectDesc; N]) -> [ObjectDesc; N] {
    // Insertion sort: tables are small and this runs at compile time.
    let mut i = 1;
    while i < N {
        let mut j = i;
        while j > 0 && t[j - 1].key() > t[j].key() {
            let tmp = t[j - 1];
            t[j - 1] = t[j];
            t[j] = tmp;
            j -= 1;
        }
        i += 1;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::super::Value;
    use super::*;

    const A: [ObjectDesc; 2] = [
        ObjectDesc::value(0x2000, "b", Access::Rw, Value::U8(0)),
        ObjectDesc::value(0x1000, "a", Access::Rw, Value::U8(0)),
    ];
    const B: [ObjectDesc; 1] = [ObjectDesc::value(0x1800, "c", Access::Rw, Value::U8(0))];
    static T: [ObjectDesc; 3] = sorted(concat(A, B));

    #[test]
    fn concat_then_sort() {
        let idx: [u16; 3] = [T[0].index, T[1].index, T[2].index];
        assert_eq!(idx, [0x1000, 0x1800, 0x2000]);
    }
}
