//! One edit to naga's SPIR-V: the BVH walk's stack loses its zero initializer.
//!
//! WGSL zero-initialises every function variable, and naga writes that as an `OpVariable` with
//! an `OpConstantNull` initializer. llvmpipe keeps a per-lane array such as the walk's stack
//! (`var stack: array<u32, MAX_DEPTH>` in shaders/packet.wgsl) in scratch memory and stores
//! the initializer one lane and one entry at a time, each under a test of the lane's mask: 64
//! entries × 8 lanes, about 2 500 instructions per walk and 5 % of a frame
//! (`ci/profile-lavapipe.sh`). The walk never reads an entry it has not pushed, except the
//! one read that it discards at an empty stack (`node = select(top, INVALID_INDEX, sp == 0u)`),
//! and an uninitialised variable's value is merely undefined in SPIR-V, so the initializer is
//! dropped. The stack is found by its type, the only array of `MAX_DEPTH` 32-bit unsigned
//! integers in the kernel; [`drop_stack_initializer`] reports how many it changed and the
//! caller checks that it was exactly one.

const OP_TYPE_INT: u32 = 21;
const OP_TYPE_ARRAY: u32 = 28;
const OP_TYPE_POINTER: u32 = 32;
const OP_CONSTANT: u32 = 43;
const OP_VARIABLE: u32 = 59;
const STORAGE_CLASS_FUNCTION: u32 = 7;
/// Words before the first instruction: magic, version, generator, bound, schema.
const HEADER_WORDS: usize = 5;

/// Removes the initializer of every function-storage `OpVariable` whose type is an array of
/// `len` 32-bit unsigned integers; returns how many it removed.
pub fn drop_stack_initializer(words: &mut Vec<u32>, len: u32) -> usize {
    use std::collections::HashSet;
    assert!(words.len() >= HEADER_WORDS, "a SPIR-V module");
    let instructions = |w: &[u32]| {
        let mut out = Vec::new();
        let mut i = HEADER_WORDS;
        while i < w.len() {
            let count = (w[i] >> 16) as usize;
            assert!(count > 0 && i + count <= w.len(), "well-formed SPIR-V");
            out.push(i..i + count);
            i += count;
        }
        out
    };
    let (mut uints, mut lengths, mut arrays, mut pointers) = (
        HashSet::new(),
        HashSet::new(),
        HashSet::new(),
        HashSet::new(),
    );
    // Types and constants precede the functions, so one pass in order sees each before use.
    let mut drop = Vec::new();
    for r in instructions(words) {
        let ins = &words[r.clone()];
        match (ins[0] & 0xffff, ins.len()) {
            (OP_TYPE_INT, 4) if ins[2] == 32 && ins[3] == 0 => {
                uints.insert(ins[1]);
            }
            (OP_CONSTANT, 4) if uints.contains(&ins[1]) && ins[3] == len => {
                lengths.insert(ins[2]);
            }
            (OP_TYPE_ARRAY, 4) if uints.contains(&ins[2]) && lengths.contains(&ins[3]) => {
                arrays.insert(ins[1]);
            }
            (OP_TYPE_POINTER, 4)
                if ins[2] == STORAGE_CLASS_FUNCTION && arrays.contains(&ins[3]) =>
            {
                pointers.insert(ins[1]);
            }
            (OP_VARIABLE, 5) if ins[3] == STORAGE_CLASS_FUNCTION && pointers.contains(&ins[1]) => {
                drop.push(r.start);
            }
            _ => {}
        }
    }
    // From the back, so earlier offsets stay valid.
    for &i in drop.iter().rev() {
        words[i] = (4 << 16) | OP_VARIABLE;
        words.remove(i + 4);
    }
    drop.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (storage class, has an initializer) of every `OpVariable`.
    fn variables(w: &[u32]) -> Vec<(u32, bool)> {
        let mut out = Vec::new();
        let mut i = HEADER_WORDS;
        while i < w.len() {
            let count = (w[i] >> 16) as usize;
            if w[i] & 0xffff == OP_VARIABLE {
                out.push((w[i + 3], count == 5));
            }
            i += count;
        }
        out
    }

    #[test]
    fn only_the_u32_array_of_the_given_length_loses_its_initializer() {
        let src = "
            @group(0) @binding(0) var<storage, read_write> out: array<u32>;
            @compute @workgroup_size(1)
            fn main() {
                var stack: array<u32, 64>;
                var floats: array<f32, 64>;
                var short: array<u32, 8>;
                var n: u32;
                let i = out[0];
                stack[i] = 1u;
                floats[i] = 2.0;
                short[i % 8u] = 3u;
                out[1] = stack[out[2]] + u32(floats[out[3]]) + short[out[4] % 8u] + n;
            }";
        let module = naga::front::wgsl::parse_str(src).unwrap();
        let info = naga::valid::Validator::new(Default::default(), Default::default())
            .validate(&module)
            .unwrap();
        let mut words =
            naga::back::spv::write_vec(&module, &info, &Default::default(), None).unwrap();
        let before = variables(&words);
        // Four function variables with initializers (the storage buffer has none).
        let initialised = |v: &[(u32, bool)]| {
            v.iter()
                .filter(|&&(class, init)| class == STORAGE_CLASS_FUNCTION && init)
                .count()
        };
        assert_eq!(initialised(&before), 4);
        let len = words.len();
        assert_eq!(drop_stack_initializer(&mut words, 64), 1);
        assert_eq!(words.len(), len - 1);
        assert_eq!(initialised(&variables(&words)), 3);
        // Nothing left to drop, and the module still parses instruction by instruction.
        assert_eq!(drop_stack_initializer(&mut words, 64), 0);
    }
}
